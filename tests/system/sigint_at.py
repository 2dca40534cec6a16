"""The ``wallmo`` command, with SIGINT sent to itself when it reaches one phase (Ctrl-C tests).

    python -m tests.system.sigint_at PHASE [wallmo arguments ...]

The process signals itself at that moment, so a test sleeps on nothing and the interrupt
lands in the phase on a fast machine and a slow one alike.  Where the phase is FMU code
(instantiate, initialize, step), the signal is sent from the slave's own Python code, while
pythonfmu's native call is on the stack: the case a KeyboardInterrupt must never reach.
Just before it signals, it writes the phase's name to the file named by $WALLMO_SIGINT_MARK,
so that a test knows the phase was reached.
"""
from __future__ import annotations

import functools
import importlib.abc
import importlib.util
import os
import signal
import sys

#: The plant's slave module and the do_step call [count] at which "step" signals.
PLANT_SLAVE = "wallmo_plant"
CONTROLLER_SLAVE = "wallmo_controller"
STEP_CALL = 50


def _signal(phase: str) -> None:
    with open(os.environ["WALLMO_SIGINT_MARK"], "a") as f:
        f.write(phase + "\n")
    os.kill(os.getpid(), signal.SIGINT)


def _before(owner, name: str, phase: str) -> None:
    """``owner.name`` signals, then runs."""
    original = getattr(owner, name)

    @functools.wraps(original)
    def wrapper(*args, **kwargs):
        _signal(phase)
        return original(*args, **kwargs)

    setattr(owner, name, wrapper)


def _after(owner, name: str, phase: str) -> None:
    """``owner.name`` runs, then signals."""
    original = getattr(owner, name)

    @functools.wraps(original)
    def wrapper(*args, **kwargs):
        result = original(*args, **kwargs)
        _signal(phase)
        return result

    setattr(owner, name, wrapper)


class _SlaveHook(importlib.abc.MetaPathFinder):
    """When pythonfmu imports slave ``module`` (inside fmi2Instantiate), call ``edit(module)``
    after it ran, or signal at once if ``edit`` is None."""

    def __init__(self, module: str, phase: str, edit=None):
        self.module, self.phase, self.edit = module, phase, edit

    def find_spec(self, name, path=None, target=None):
        if name != self.module:
            return None
        sys.meta_path.remove(self)
        if self.edit is None:
            _signal(self.phase)                 # in the import pythonfmu makes: native code below
            return None
        spec = importlib.util.find_spec(name)
        run = spec.loader.exec_module

        def exec_module(module):
            run(module)
            self.edit(module)

        spec.loader.exec_module = exec_module
        return spec


def _slave_class(module):
    from pythonfmu import Fmi2Slave

    return next(v for v in vars(module).values()
                if isinstance(v, type) and issubclass(v, Fmi2Slave) and v is not Fmi2Slave)


def _signal_in_do_step(module) -> None:
    cls = _slave_class(module)
    original, calls = cls.do_step, [0]

    def do_step(self, t, h):
        calls[0] += 1
        if calls[0] == STEP_CALL:
            _signal("step")
        return original(self, t, h)

    cls.do_step = do_step


def _arm(phase: str) -> None:
    if phase == "parse":
        import argparse
        _before(argparse.ArgumentParser, "parse_args", phase)
    elif phase == "build":
        from wallmo.system.fmu_build import incremental
        _before(incremental, "build_fmu", phase)
    elif phase == "unpack":
        import fmpy.ssp.simulation as fmpy_ssp
        _before(fmpy_ssp, "extract", phase)
    elif phase == "instantiate":
        sys.meta_path.insert(0, _SlaveHook(PLANT_SLAVE, phase))
    elif phase == "initialize":
        sys.meta_path.insert(0, _SlaveHook(CONTROLLER_SLAVE, phase, lambda m: _before(
            _slave_class(m), "exit_initialization_mode", phase)))
    elif phase == "step":
        sys.meta_path.insert(0, _SlaveHook(PLANT_SLAVE, phase, _signal_in_do_step))
    elif phase == "write":
        from wallmo.system.masters import run
        _before(run, "write_csv", phase)
    elif phase == "sweep-start":
        import dask.distributed
        _before(dask.distributed, "LocalCluster", phase)    # while the workers start
    elif phase == "sweep-scatter":
        import distributed
        scatter = distributed.Client._scatter

        async def _scatter(self, *args, **kwargs):       # on dask's loop: the SSP on its way
            _signal(phase)
            return await scatter(self, *args, **kwargs)

        distributed.Client._scatter = _scatter
    elif phase == "exit":
        from wallmo import cli
        _after(cli, "main", phase)
    else:
        raise SystemExit(f"sigint_at: unknown phase {phase!r}")


def as_from_a_terminal() -> None:
    """SIGINT as a program started from a terminal has it (not blocked, Python's handler),
    whatever the test process that started this one had."""
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    signal.signal(signal.SIGINT, signal.default_int_handler)


if __name__ == "__main__":
    as_from_a_terminal()
    _arm(sys.argv[1])
    sys.argv = ["wallmo", *sys.argv[2:]]
    from wallmo.console import script

    script()
