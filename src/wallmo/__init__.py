"""wallmo: the WallMo glass-panel mounting robot (Sloth & Pedersen, IFAC 2017).

The core modules are plain Python (standard library only) and know nothing
of FMI: :mod:`~wallmo.robot.params` (the paper's tables), :mod:`~wallmo.robot.kinematics`,
:mod:`~wallmo.robot.dynamics`, :mod:`~wallmo.robot.drives`, :mod:`~wallmo.robot.plant`,
:mod:`~wallmo.control.primitives`, :mod:`~wallmo.control.limits`, :mod:`~wallmo.control.controller`
with its :mod:`~wallmo.control.strategies` (and the robust one's :mod:`~wallmo.control.pathspeed`),
:mod:`~wallmo.robot.state`, :mod:`~wallmo.operation.joystick`, :mod:`~wallmo.operation.scenarios` and
:mod:`~wallmo.signals`; they are what the FMUs bundle.  Host-side,
with numpy: :mod:`~wallmo.simulation` (the reference simulation, exported
here as :func:`simulate`), :mod:`~wallmo.analysis` and :mod:`~wallmo.robot.arrays`
(the kinematics and dynamics as numpy arrays).  SI units throughout.

Runs of the FMUs on the SSP, with your own FMUs in place of ours, are the API of
:mod:`wallmo.api` (``wallmo.run``, ``wallmo.compare``, ``wallmo.check_fmu``, ...),
imported on first use.
"""
import importlib

#: The Python API of runs on the SSP (:mod:`wallmo.api`): its ``__all__`` but FIELDS and UNITS,
#: which come from the lighter :mod:`wallmo.signals`.
API = ("MASTERS", "run", "compare", "check_fmu", "Result", "RunError", "RunFailed", "path_error", "targets",
       "target_miss", "targets_hit", "efforts_within_limits", "end_stop_time", "nan_values", "summary_json",
       "export")
#: Submodules reachable as attributes after a bare ``import wallmo`` (imported on first use).
SUBMODULES = ("api",)

#: Every exported name and the module it comes from, imported on first use: importing wallmo
#: itself loads nothing (not numpy, not fmpy), so that the ``wallmo`` command takes Ctrl-C
#: from its first moment (wallmo.console).
EXPORTS = {"DEFAULT": "robot.params", "RobotParams": "robot.params", "FIELDS": "signals", "UNITS": "signals",
           "simulate": "simulation", **{name: "api" for name in API}}

__all__ = list(EXPORTS)
__version__ = "0.1.0"


def __getattr__(name: str):
    if name in EXPORTS:
        return getattr(importlib.import_module(f".{EXPORTS[name]}", __name__), name)
    if name in SUBMODULES:
        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module 'wallmo' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(EXPORTS) | set(SUBMODULES))
