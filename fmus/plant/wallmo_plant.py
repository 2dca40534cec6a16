"""WallMoPlant: FMI 2.0 co-simulation slave over ``wallmo.plant.Plant``.

Joint order (q1 revolute [rad], q2 prismatic [m], q3 revolute [rad]).  The
plant integrates the arm with its velocity-PID drives, holding the joint-speed
references qd_ref1..3 over each communication step.  Defaults give the install
scenario.  The core is the copy bundled in this FMU's resources.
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

FMU_TAG = "plant"


def variables(core) -> tuple[Var, ...]:
    """WallMoPlant's interface; ranges come from the core's parameters."""
    p = core.params.DEFAULT
    joint = ("q1 (revolute)", "q2 (prismatic)", "q3 (revolute)")
    q_unit = ("rad", "m", "rad")
    qd_unit = ("rad/s", "m/s", "rad/s")
    tau_unit = ("N.m", "N", "N.m")
    out: list[Var] = []
    for i in range(3):
        out.append(Var(f"q{i + 1}_0", "Real", "parameter", f"Start position of joint {joint[i]}",
                       q_unit[i], p.q_min[i], p.q_max[i]))
    out += [
        Var("payload", "Real", "parameter", "Mass of link 3 with its glass panel (m3)", "kg",
            core.params.PAYLOAD_RANGE[0], core.params.PAYLOAD_RANGE[1]),
        Var("h_int", "Real", "parameter", "Internal RK4 step (> 0); each communication step is split "
            "into ceil(h/h_int) substeps", "s", 0.0, core.plant.H_INT_MAX),
    ]
    for i in range(3):
        out.append(Var(f"qd_ref{i + 1}", "Real", "input", f"Speed reference of joint {joint[i]}", qd_unit[i]))
    for i in range(3):
        out.append(Var(f"q{i + 1}", "Real", "output", f"Position of joint {joint[i]}", q_unit[i]))
    for i in range(3):
        out.append(Var(f"qd{i + 1}", "Real", "output", f"Speed of joint {joint[i]}", qd_unit[i]))
    for i in range(3):
        out.append(Var(f"tau{i + 1}", "Real", "output", f"Applied (saturated) drive effort of joint {joint[i]}",
                       tau_unit[i]))
    for i in range(3):
        out.append(Var(f"sat{i + 1}", "Boolean", "output", f"True while the drive of joint {joint[i]} "
                       "is at its torque limit"))
    for i in range(3):
        out.append(Var(f"stop{i + 1}", "Boolean", "output", f"True while joint {joint[i]} is at an end stop"))
    out += [
        Var("x", "Real", "output", "Tool (panel top) x in the base frame", "m"),
        Var("y", "Real", "output", "Tool (panel top) y in the base frame", "m"),
        Var("theta", "Real", "output", "Panel angle, 0 = vertical", "rad"),
    ]
    return tuple(out)


class WallMoPlant(Fmi2Slave):
    """WallMo arm with its drives (plant of the co-simulation)."""

    author = "wallmo project"
    description = "WallMo glass-panel mounting robot: 3-joint arm dynamics with velocity-PID drives"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._core = load_core(self.resources, FMU_TAG)
        self._vars = variables(self._core)
        install = self._core.scenarios.get("install")
        self.q1_0, self.q2_0, self.q3_0 = (float(v) for v in install.q0)
        self.payload = float(install.payload)
        self.h_int = float(install.h_int)
        self.qd_ref1 = self.qd_ref2 = self.qd_ref3 = 0.0
        self._plant = None
        self._failed: Optional[str] = None
        self._publish(self._make_plant())
        declare(self, self._vars)

    def _make_plant(self):
        """A core Plant from the current parameter values (raises ValueError on bad ones)."""
        return self._core.plant.Plant((self.q1_0, self.q2_0, self.q3_0), payload=self.payload, h_int=self.h_int)

    def _publish(self, plant) -> None:
        """Copy the plant's state to the output attributes."""
        self.q1, self.q2, self.q3 = (float(v) for v in plant.q)
        self.qd1, self.qd2, self.qd3 = (float(v) for v in plant.qd)
        self.tau1, self.tau2, self.tau3 = (float(v) for v in plant.tau)
        self.sat1, self.sat2, self.sat3 = (bool(v) for v in plant.sat)
        self.stop1, self.stop2, self.stop3 = (bool(v) for v in plant.stop)
        self.x, self.y, self.theta = (float(v) for v in plant.pose)

    def exit_initialization_mode(self):
        # Never raises (see failure()): a bad parameter is logged, and every do_step discards.
        self._failed = first_error(self, self._vars, "parameter")
        if self._failed is None:
            try:
                self._plant = self._make_plant()
                self._publish(self._plant)
            except Exception as e:
                self._failed = failure(e)
        if self._failed is not None:
            report(self, self._failed)

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self._failed is not None:
            msg = f"initialisation failed: {self._failed}"
        elif self._plant is None:
            msg = "do_step called before exit_initialization_mode"
        else:
            msg = first_error(self, self._vars, "input") or step_error(current_time, step_size)
        if msg is None:
            try:
                self._plant.step((self.qd_ref1, self.qd_ref2, self.qd_ref3), step_size)
                self._publish(self._plant)
                return True
            except Exception as e:
                msg = failure(e)
        report(self, f"t = {current_time:g} s: {msg}")
        return False

    def _get_fmu_state(self):
        state = super()._get_fmu_state()
        state["_core_state"] = None if self._plant is None else [float(v) for v in self._plant.get_state()]
        return state

    def _set_fmu_state(self, state):
        state = dict(state)
        core_state = state.pop("_core_state", None)
        try:
            super()._set_fmu_state(state)
            if core_state is not None:
                if self._plant is None:
                    self._plant = self._make_plant()
                self._plant.set_state(tuple(core_state))
                self._publish(self._plant)
        except Exception as e:        # never raise (see failure()); refuse to step instead
            self._failed = f"cannot restore the FMU state: {failure(e)}"
            report(self, self._failed)
