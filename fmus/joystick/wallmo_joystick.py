"""WallMoJoystick: FMI 2.0 co-simulation slave playing back an operator profile.

The profile (columns time, mode, alpha, knob) is one of the core's scenarios
or a CSV file.  At the end of ``do_step(t, h)`` the outputs are the profile
sampled at t + h (alpha and knob interpolated linearly, mode piecewise
constant); after initialisation they are the profile at the start time.
"""
from __future__ import annotations

# ---- shared FMU helpers: keep this block identical in the three slaves (tests/fmu checks it) ----
import importlib
import importlib.util
import math
import sys
from pathlib import Path
from typing import Any, NamedTuple, Optional

from pythonfmu import Boolean, Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real, String
from pythonfmu.enums import Fmi2Status

#: Folder of the bundled core inside the FMU's resources (never named ``wallmo``:
#: pythonfmu puts resources/ on the host's sys.path).
CORE_DIR = "_wallmo_core"


class Var(NamedTuple):
    """One FMU variable: the single place for its type, causality, unit, range and description."""

    name: str
    type: str  #: "Real", "Integer", "Boolean" or "String"
    causality: str  #: "parameter", "input" or "output"
    description: str
    unit: Optional[str] = None  #: unit symbol (FMI UnitDefinitions name), Real only
    min: Optional[float] = None  #: inclusive lower bound, or None
    max: Optional[float] = None  #: inclusive upper bound, or None


_VAR_TYPES = {"Real": Real, "Integer": Integer, "Boolean": Boolean, "String": String}


def declare(slave: Fmi2Slave, variables: tuple[Var, ...]) -> None:
    """Register ``variables`` with pythonfmu (attributes of the same name must exist).

    Parameters are fixed; Integer/Boolean variables are discrete; outputs are
    initial=exact, so their start value is the attribute's value now.
    """
    for v in variables:
        kw: dict[str, Any] = {"causality": getattr(Fmi2Causality, v.causality), "description": v.description}
        if v.causality == "parameter":
            kw["variability"] = Fmi2Variability.fixed
        elif v.type in ("Integer", "Boolean"):
            kw["variability"] = Fmi2Variability.discrete
        if v.causality == "output":
            kw["initial"] = Fmi2Initial.exact
        slave.register_variable(_VAR_TYPES[v.type](v.name, **kw))


def load_core(resources: str, fmu: str):
    """The core bundled in ``resources/_wallmo_core``, imported under a private name.

    The name ``_wallmo_core_<fmu>_<bundle id>`` never collides with the host's
    ``wallmo`` (which sys.modules would otherwise hand out silently), nor with
    another build of the core.
    """
    root = Path(resources) / CORE_DIR
    bundle_id = (root / "BUNDLE_ID").read_text(encoding="utf-8").strip()
    name = f"_wallmo_core_{fmu}_{bundle_id}"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(
            name, root / "__init__.py", submodule_search_locations=[str(root)])
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        try:
            spec.loader.exec_module(module)
            for sub in sorted(p.stem for p in root.glob("*.py") if p.stem != "__init__"):
                importlib.import_module(f"{name}.{sub}")  # eager: the unzip folder may go away
        except BaseException:
            for key in [k for k in sys.modules if k == name or k.startswith(name + ".")]:
                del sys.modules[key]
            raise
    return sys.modules[name]


def range_error(v: Var, value: Any) -> Optional[str]:
    """A message naming variable, value and allowed range if ``value`` is not allowed, else None."""
    unit = f" {v.unit}" if v.unit else ""
    if v.type in ("Real", "Integer") and not math.isfinite(value):
        return f"{v.name} = {value!r}{unit} is not a finite number"
    lo = -math.inf if v.min is None else v.min
    hi = math.inf if v.max is None else v.max
    if v.type in ("Real", "Integer") and not lo <= value <= hi:
        return f"{v.name} = {value!r}{unit} is outside the allowed range [{lo:g}, {hi:g}]{unit}"
    return None


def first_error(slave: Fmi2Slave, variables: tuple[Var, ...], causality: str) -> Optional[str]:
    """The first range_error among the variables of ``causality``, or None."""
    for v in variables:
        if v.causality == causality:
            msg = range_error(v, getattr(slave, v.name))
            if msg:
                return msg
    return None

def failure(e: Exception) -> str:
    """Log text of an exception caught in an FMI call (slaves never let one escape:
    pythonfmu 0.7.0 turns it into fmi2Fatal and then frees its Python objects twice in
    fmi2FreeInstance, which corrupts the host interpreter)."""
    return str(e) if isinstance(e, ValueError) else f"internal error: {type(e).__name__}: {e}"


def step_error(current_time: float, step_size: float) -> Optional[str]:
    """A message if (current_time, step_size) is not a valid communication step, else None."""
    if not (math.isfinite(current_time) and math.isfinite(step_size) and step_size > 0):
        return f"communication step t = {current_time!r} s, h = {step_size!r} s: need finite t and h > 0 s"
    return None

def report(slave: Fmi2Slave, msg: str) -> None:
    """Log an error through FMI and also write it to stderr: pythonfmu drops log messages
    unless the master instantiated with loggingOn, and fmpy's SSP master never does."""
    slave.log(msg, status=Fmi2Status.error)
    print(f"{slave.modelName} '{slave.instance_name}': error: {msg}", file=sys.stderr, flush=True)
# ---- end of shared FMU helpers ----

FMU_TAG = "joystick"
#: CSV in the FMU's resources used when scenario = 0 and profile_file is empty
#: (written by build_fmus.embed_profile into a per-run copy of the FMU).
DEFAULT_PROFILE = "default_profile.csv"
#: Scenario used when no profile is embedded.
DEFAULT_SCENARIO = 4


def variables(core) -> tuple[Var, ...]:
    """WallMoJoystick's interface; scenario ids come from the core."""
    ids = core.scenarios.SCENARIO_IDS
    names = ", ".join(f"{k} {v}" for k, v in sorted(ids.items()))
    modes = ", ".join(f"{k} {v}" for k, v in sorted(core.controller.MODES.items()))
    return (
        Var("scenario", "Integer", "parameter", f"Profile to play: {names}, 0 the CSV in profile_file "
            f"(or, if that is empty, the CSV embedded in the FMU)", None, 0, max(ids)),
        Var("profile_file", "String", "parameter", "Path of a CSV with columns time, mode, alpha, knob "
            "(used when scenario = 0)"),
        Var("mode", "Integer", "output", f"Joystick mode: {modes}"),
        Var("alpha", "Real", "output", "Joystick deflection in [-1, 1]"),
        Var("knob", "Real", "output", "Speed knob in [0, 1]"),
    )


class WallMoJoystick(Fmi2Slave):
    """Operator joystick: plays back a time profile of (mode, alpha, knob)."""

    author = "wallmo project"
    description = "WallMo joystick: operator profile playback (mode, deflection, speed knob)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._core = load_core(self.resources, FMU_TAG)
        self._vars = variables(self._core)
        self._embedded = Path(self.resources) / DEFAULT_PROFILE
        self.scenario = 0 if self._embedded.is_file() else DEFAULT_SCENARIO
        self.profile_file = ""
        self._start_time = 0.0
        self._profile = None
        self._failed: Optional[str] = None
        self._publish(self._load_profile().sample(self._start_time))
        declare(self, self._vars)

    def _load_profile(self):
        """The profile selected by the parameters (raises ValueError naming the problem)."""
        n = int(self.scenario)
        if n != 0:
            ids = self._core.scenarios.SCENARIO_IDS
            if n not in ids:
                raise ValueError(f"scenario = {n} is not one of {sorted(ids)} or 0")
            return self._core.scenarios.get(ids[n]).profile
        path = str(self.profile_file).strip()
        if not path:
            if not self._embedded.is_file():
                raise ValueError("scenario = 0 needs profile_file (this FMU has no embedded profile)")
            path = str(self._embedded)
        return self._core.joystick.Profile.from_csv(path)

    def _publish(self, sample) -> None:
        mode, alpha, knob = sample
        self.mode, self.alpha, self.knob = int(mode), float(alpha), float(knob)

    def setup_experiment(self, start_time: float, stop_time=None, tolerance=None):
        self._start_time = float(start_time)

    def exit_initialization_mode(self):
        # Never raises (see failure()): a bad parameter is logged, and every do_step discards.
        self._failed = first_error(self, self._vars, "parameter")
        if self._failed is None:
            try:
                self._profile = self._load_profile()
                self._publish(self._profile.sample(self._start_time))
            except Exception as e:
                self._failed = failure(e)
        if self._failed is not None:
            report(self, self._failed)

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self._failed is not None:
            msg = f"initialisation failed: {self._failed}"
        elif self._profile is None:
            msg = "do_step called before exit_initialization_mode"
        else:
            msg = step_error(current_time, step_size)
        if msg is None:
            try:
                self._publish(self._profile.sample(current_time + step_size))
                return True
            except Exception as e:
                msg = failure(e)
        report(self, f"t = {current_time:g} s: {msg}")
        return False
