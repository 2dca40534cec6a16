"""WallMoController: FMI 2.0 co-simulation slave over ``wallmo.controller.Controller``.

Turns the operator's joystick (mode, alpha, knob) and the measured joint state
into joint-speed references qd_ref1..3 (path generator + operational-space
P control, paper Sections 4-5).  It holds (qd_ref = 0) until it has seen a
valid plant state, so the 0.0 inputs a master sends before its first exchange
are harmless.  Defaults give the install scenario.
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

FMU_TAG = "controller"


def variables(core) -> tuple[Var, ...]:
    """WallMoController's interface; ranges come from the core."""
    strategies = core.controller.STRATEGIES
    modes = core.controller.MODES
    joint = ("q1 (revolute)", "q2 (prismatic)", "q3 (revolute)")
    q_unit = ("rad", "m", "rad")
    qd_unit = ("rad/s", "m/s", "rad/s")
    tau_unit = ("N.m", "N", "N.m")
    names = ", ".join(f"{k} {v}" for k, v in sorted(strategies.items()))
    mode_names = ", ".join(f"{k} {v}" for k, v in sorted(modes.items()))
    out = [
        Var("strategy", "Integer", "parameter", f"Control strategy: {names}", None,
            min(strategies), max(strategies)),
        Var("s_max_move", "Real", "parameter", "Top path speed in Move (knob = 1)", "m/s", 0.0),
        Var("s_max_slide", "Real", "parameter", "Top path speed in Slide (knob = 1)", "rad/s", 0.0),
        Var("s_max_lift", "Real", "parameter", "Top path speed in Lift (knob = 1)", "m/s", 0.0),
        Var("Kp_x", "Real", "parameter", "Operational-space P gain on x", "1/s", 0.0),
        Var("Kp_y", "Real", "parameter", "Operational-space P gain on y", "1/s", 0.0),
        Var("Kp_theta", "Real", "parameter", "Operational-space P gain on theta", "1/s", 0.0),
        Var("mode", "Integer", "input", f"Joystick mode: {mode_names}", None, min(modes), max(modes)),
        Var("alpha", "Real", "input", "Joystick deflection (sign = direction along the path)", None, -1.0, 1.0),
        Var("knob", "Real", "input", "Speed knob, scales the top path speed", None, 0.0, 1.0),
    ]
    out += [Var(f"q{i + 1}", "Real", "input", f"Measured position of joint {joint[i]}", q_unit[i])
            for i in range(3)]
    out += [Var(f"qd{i + 1}", "Real", "input", f"Measured speed of joint {joint[i]}", qd_unit[i])
            for i in range(3)]
    out += [Var(f"tau{i + 1}", "Real", "input", f"Applied drive effort of joint {joint[i]}", tau_unit[i])
            for i in range(3)]
    out += [Var(f"sat{i + 1}", "Boolean", "input", f"True while the drive of joint {joint[i]} is at its limit")
            for i in range(3)]
    out += [Var(f"qd_ref{i + 1}", "Real", "output", f"Speed reference of joint {joint[i]}", qd_unit[i])
            for i in range(3)]
    out += [
        Var("s", "Real", "output", "Path parameter (distance along the path: m in Move/Lift, rad in Slide)"),
        Var("s_dot", "Real", "output", "Path speed ds/dt (m/s in Move/Lift, rad/s in Slide)"),
        Var("x_ref", "Real", "output", "Reference tool x", "m"),
        Var("y_ref", "Real", "output", "Reference tool y", "m"),
        Var("theta_ref", "Real", "output", "Reference panel angle", "rad"),
        Var("lead", "Integer", "output", "Who limits the path speed: 0 joystick, 1-3 the joint that leads"),
    ]
    return tuple(out)


class WallMoController(Fmi2Slave):
    """WallMo path generator and operational-space controller."""

    author = "wallmo project"
    description = "WallMo controller: joystick path generator with joint-speed references"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._core = load_core(self.resources, FMU_TAG)
        self._vars = variables(self._core)
        install = self._core.scenarios.get("install")
        self.strategy = 0
        self.s_max_move, self.s_max_slide, self.s_max_lift = (float(v) for v in install.s_max)
        self.Kp_x, self.Kp_y, self.Kp_theta = (float(v) for v in self._core.params.DEFAULT.kp_os)
        self.mode = 0
        self.alpha = self.knob = 0.0
        self.q1 = self.q2 = self.q3 = 0.0
        self.qd1 = self.qd2 = self.qd3 = 0.0
        self.tau1 = self.tau2 = self.tau3 = 0.0
        self.sat1 = self.sat2 = self.sat3 = False
        self._ctrl = None
        self._failed: Optional[str] = None
        self._publish(self._make_controller())
        declare(self, self._vars)

    def _make_controller(self):
        """A core Controller from the current parameter values (raises ValueError on bad ones)."""
        return self._core.controller.Controller(
            strategy=int(self.strategy),
            s_max=(self.s_max_move, self.s_max_slide, self.s_max_lift),
            kp=(self.Kp_x, self.Kp_y, self.Kp_theta))

    def _publish(self, ctrl) -> None:
        """Copy the controller's outputs to the output attributes."""
        self.qd_ref1, self.qd_ref2, self.qd_ref3 = (float(v) for v in ctrl.qd_ref)
        self.s, self.s_dot = float(ctrl.s), float(ctrl.s_dot)
        self.x_ref, self.y_ref, self.theta_ref = float(ctrl.x_ref), float(ctrl.y_ref), float(ctrl.theta_ref)
        self.lead = int(ctrl.lead)

    def exit_initialization_mode(self):
        # Never raises (see failure()): a bad parameter is logged, and every do_step discards.
        self._failed = first_error(self, self._vars, "parameter")
        if self._failed is None:
            try:
                self._ctrl = self._make_controller()
                self._publish(self._ctrl)
            except Exception as e:
                self._failed = failure(e)
        if self._failed is not None:
            report(self, self._failed)

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self._failed is not None:
            msg = f"initialisation failed: {self._failed}"
        elif self._ctrl is None:
            msg = "do_step called before exit_initialization_mode"
        else:
            msg = first_error(self, self._vars, "input") or step_error(current_time, step_size)
        if msg is None:
            try:
                self._ctrl.step(current_time, step_size, int(self.mode), self.alpha, self.knob,
                                (self.q1, self.q2, self.q3), (self.qd1, self.qd2, self.qd3),
                                (self.tau1, self.tau2, self.tau3), (self.sat1, self.sat2, self.sat3))
                self._publish(self._ctrl)
                return True
            except Exception as e:
                msg = failure(e)
        report(self, f"t = {current_time:g} s: {msg}")
        return False

    def _get_fmu_state(self):
        state = super()._get_fmu_state()
        state["_core_state"] = None if self._ctrl is None else [float(v) for v in self._ctrl.get_state()]
        return state

    def _set_fmu_state(self, state):
        state = dict(state)
        core_state = state.pop("_core_state", None)
        try:
            super()._set_fmu_state(state)
            if core_state is not None:
                if self._ctrl is None:
                    self._ctrl = self._make_controller()
                self._ctrl.set_state(tuple(core_state))
                self._publish(self._ctrl)
        except Exception as e:        # never raise (see failure()); refuse to step instead
            self._failed = f"cannot restore the FMU state: {failure(e)}"
            report(self, self._failed)
