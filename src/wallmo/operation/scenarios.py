"""Built-in scenarios: start pose, payload, path speeds and the operator's joystick profile.

Every number that defines a scenario is typed here once; the FMUs' default
parameters, the SSP's .ssv files and the reference simulation all read them.

* ``hold``  - mode 0 at the lift start pose: the arm must keep its pose.
* ``lift``  - the paper's Section 6: from q0 = (1.1 rad, 0.8 m, 0.4708 rad)
  (panel vertical, theta = 0), mode Lift, alpha ramps 0 -> 1 over 0.2 s then
  holds, s_max = 3 m/s, 0.25 s.  Nominal saturates joint 1 (from the third
  step; joint 3 too near the end) and leaves the path (Fig. 9); the reference
  stays inside q2's range.
* ``slide`` - same start and stick profile, mode Slide, s_max = 3 rad/s:
  the stick asks for a 0.45 rad tilt; the joint-limit guard brakes the path
  near the edge of the safe workspace, so the panel tilts by about 0.16 rad
  in the run (90 kg).  Nominal saturates joint 3 (alpha = -1: joints 1 and 3).
* ``move``  - same start and stick profile, mode Move, s_max = 1.5 m/s:
  the stick asks for 0.22 m in x; the guard brakes the path, which covers
  about 0.08 m in the run.  Nominal saturates joint 3 (alpha = -1: joints 1 and 3).
* ``install`` - the 3-step installation of Fig. 5 at operator speeds where
  no drive saturates: Move the panel top under the top rail (x = rail_x),
  Slide it into the top rail until the panel is vertical (the top rises by
  2 delta_y (1 - cos theta0) into the rail), then Lift (lower) it until the
  top is at seat_y, which seats the panel's bottom in the bottom rail.
* ``operator`` - the same install with an operator in the loop
  (:mod:`wallmo.operation.operator`): the joystick watches the panel with a reaction
  delay and pushes the stick for each primitive until the panel is at its
  target, at the full stick speeds FULL_STICK_S_MAX; the run lasts half the
  open-loop install's time.

Scenario parameters are keyword arguments of the builders (see
:data:`BUILDERS`); :func:`get` makes a scenario by name.
"""
from __future__ import annotations

import inspect
import math
from dataclasses import dataclass, field, replace
from functools import partial
from typing import Any, Callable

from ..control.primitives import OPERATOR_S_MAX, Mode
from ..robot.drives import HELD, SETPOINT_MODES
from ..robot.kinematics import check_joint_limits, forward
from ..robot.params import DEFAULT, H_INT_MAX, H_INT_MIN
from .joystick import Profile
from .operator import REACTION_DELAY, REACTION_DELAY_MAX, Operator

#: Start joints of the paper's Lift simulation (panel vertical) [rad, m, rad].
LIFT_Q0 = (1.1, 0.8, 0.4708)
#: Rise of the panel at which a Lift's time is taken [m] (the paper's Figs. 9 and 11 end there),
#: and that time's key and label in a run's summary.
LIFT_DISTANCE = 0.3
LIFT_TIME = (f"lift_time_{LIFT_DISTANCE:g}m_s", f"Lift: time to y0 + {LIFT_DISTANCE:g} m [s]")
#: How close the panel must come to a target: position [m] (also the study's path error
#: goal and the plots' dashed line) and angle [rad].
POSITION_TOLERANCE = 1.5e-3
ANGLE_TOLERANCE = 1e-3
#: Default control (communication) period [s].
STEP = 1e-3
#: Largest default internal (RK4) step of the plant [s]: a run's h_int is min(step, H_INT)
#: unless it is set.
H_INT = 1e-3
#: Most communication steps a run may take.  A run keeps every step's row in memory (about 300
#: bytes a row, 300 MB at this limit) and takes about 1 ms a step under fmpy, a quarter of an
#: hour here; a stop time that asks for more is nearly always a typo (``--stop-time 1e9``
#: would start 10^12 steps and never end), so it is refused before the run starts rather
#: than warned about.  Split a longer study into runs, or take a longer step.
MAX_STEPS = 1_000_000
#: Full stick speeds of the fast install (Move [m/s], Slide [rad/s], Lift [m/s]): the top speeds
#: of the saturation study.
FULL_STICK_S_MAX = (1.5, 3.0, 3.0)

#: Install scenario: start joints (panel tilted by 0.14 rad) [rad, m, rad].
INSTALL_Q0 = (1.0, 0.8, 0.7108)
#: Install scenario: x of the rails' centre line at the panel top [m].
INSTALL_RAIL_X = 0.75
#: Install scenario: y of the panel top when seated in the bottom rail [m].
INSTALL_SEAT_Y = 1.615
#: Time the stick takes from rest to full deflection and back [s].
INSTALL_RAMP = 0.25
#: Pause between two primitives, stick at rest [s].
INSTALL_PAUSE = 0.5


@dataclass(frozen=True)
class OperatorTask:
    """What an operator in the loop is told: the rails (``rail_x``, ``seat_y`` [m]) and their
    reaction ``delay`` [s] (see :class:`wallmo.operation.operator.Operator`)."""

    rail_x: float
    seat_y: float
    delay: float = REACTION_DELAY


@dataclass(frozen=True)
class Scenario:
    """A runnable scenario.

    Attributes: ``q0`` start joints [rad, m, rad]; ``payload`` [kg]; ``s_max``
    (Move [m/s], Slide [rad/s], Lift [m/s]); ``stop_time`` [s]; ``step``
    control period [s]; ``profile`` the joystick; ``targets`` extra
    scenario values (e.g. rail positions) for checks and summaries;
    ``operator`` an operator in the loop who works the stick instead of
    ``profile`` (which then only holds the stick at rest), or None;
    ``setpoint_mode`` how the plant's drives take their speed setpoints
    (:data:`wallmo.robot.drives.SETPOINT_MODES`: 0 held over the step, the paper's; 1 interpolated).
    """

    name: str
    q0: tuple[float, float, float]
    profile: Profile
    s_max: tuple[float, float, float] = OPERATOR_S_MAX
    payload: float = DEFAULT.m3
    stop_time: float = 0.25
    step: float = STEP
    h_int: float = STEP
    targets: dict[str, float] = field(default_factory=dict)
    operator: OperatorTask | None = None
    setpoint_mode: int = HELD

    def stick(self):
        """A fresh joystick for one run: ``start(t0)`` and ``step(t, h, pose)`` give
        (mode, alpha, knob) (the operator in the loop, else the profile)."""
        if self.operator is None:
            return self.profile
        return Operator(self.operator.rail_x, self.operator.seat_y, self.s_max, self.operator.delay)

    def with_changes(self, **changes: Any) -> "Scenario":
        return replace(self, **changes)

    @property
    def n_steps(self) -> int:
        """Communication steps of a run: the stop time at its nearest whole step."""
        return int(round(self.stop_time / self.step))


def _h_int(step: float, h_int: float | None) -> float:
    """The plant's internal step [s]: ``h_int``, or by default the step but at most H_INT."""
    return float(min(step, H_INT) if h_int is None else h_int)


def _ramp_profile(mode: int, ramp: float, alpha: float, knob: float, stop_time: float,
                  hold: float | None = None) -> Profile:
    """Stick from 0 to alpha over ``ramp`` [s]; held, or after ``hold`` [s] back to 0 over ``ramp``."""
    rows = [(0.0, mode, 0.0, knob), (ramp, mode, alpha, knob)]
    if hold is not None:
        rows += [(ramp + hold, mode, alpha, knob), (2 * ramp + hold, mode, 0.0, knob)]
    if stop_time > rows[-1][0]:
        rows.append((stop_time, mode, rows[-1][2], knob))
    return Profile.from_rows(rows, source=f"<mode {mode} ramp>")


def _single(name: str, mode: int, s_max_default: float, q0=LIFT_Q0, payload=DEFAULT.m3,
            s_max: float | None = None, step=STEP, stop_time=0.25, ramp=0.2, alpha=1.0,
            knob=1.0, h_int: float | None = None, hold: float | None = None,
            setpoint_mode: int = HELD) -> Scenario:
    speeds = list(OPERATOR_S_MAX)
    if mode:
        speeds[mode - 1] = s_max_default if s_max is None else float(s_max)
    q0 = tuple(float(v) for v in q0)
    check_joint_limits(q0, DEFAULT)
    if hold is not None and not (math.isfinite(hold) and hold >= 0):
        raise ValueError(f"{name}: hold = {hold!r} s must be >= 0 s (or None: the stick stays deflected)")
    return Scenario(name, q0, _ramp_profile(mode, ramp, alpha, knob, stop_time, hold), tuple(speeds),
                    float(payload), float(stop_time), float(step), _h_int(step, h_int),
                    setpoint_mode=int(setpoint_mode))


def _ramp_builder(name: str, mode: int, s_max_default: float, stop_time: float, doc: str):
    builder = partial(_single, name, mode, s_max_default, stop_time=stop_time)
    builder.__doc__ = doc
    builder.mode = mode             # for defaults(): which of the Scenario's s_max is this s_max
    return builder


#: Mode 0 at the lift start pose: keep the pose.
hold = _ramp_builder("hold", Mode.HOLD, 0.0, 0.5, "Mode 0: keep the pose (parameters as lift).")
#: The paper's Lift: s_max = 3 m/s; alpha 0 -> 1 over 0.2 s, then held; 0.25 s.
lift = _ramp_builder("lift", Mode.LIFT, 3.0, 0.25, "The paper's Section 6 Lift.")
#: Slide at s_max = 3 rad/s with the lift stick profile; nominal saturates.
slide = _ramp_builder("slide", Mode.SLIDE, 3.0, 0.25, "Slide with the lift stick profile.")
#: Move at s_max = 1.5 m/s with the lift stick profile; nominal saturates.
move = _ramp_builder("move", Mode.MOVE, 1.5, 0.25, "Move with the lift stick profile.")


def _stroke(t: float, mode: int, distance: float, speed: float, ramp: float, pause: float,
            rows: list) -> float:
    """Append a stick stroke (trapezoid) that travels ``distance`` along s at top ``speed``."""
    alpha = math.copysign(1.0, distance) if distance else 0.0
    hold_time = abs(distance) / speed - ramp     # area of the trapezoid = speed * (ramp + hold)
    if hold_time < 0:
        # short stroke: a triangle of lower height
        alpha *= abs(distance) / (speed * ramp)
        hold_time = 0.0
    rows += [(t, mode, 0.0, 1.0), (t + ramp, mode, alpha, 1.0),
             (t + ramp + hold_time, mode, alpha, 1.0), (t + 2 * ramp + hold_time, mode, 0.0, 1.0)]
    return t + 2 * ramp + hold_time + pause


def install(q0=INSTALL_Q0, payload=DEFAULT.m3, s_max=OPERATOR_S_MAX, step=STEP,
            rail_x=INSTALL_RAIL_X, seat_y=INSTALL_SEAT_Y, ramp=INSTALL_RAMP,
            pause=INSTALL_PAUSE, stop_time: float | None = None,
            h_int: float | None = None, setpoint_mode: int = HELD) -> Scenario:
    """Fig. 5: Move under the top rail, Slide in until vertical, Lift into the bottom rail.

    The stick profile is computed from the start pose and the rail
    positions, so that at speeds where no drive saturates the primitives
    travel exactly: Move by rail_x - x0, Slide by -theta0, Lift to seat_y.
    """
    q0 = tuple(float(v) for v in q0)
    check_joint_limits(q0, DEFAULT)
    s_max = tuple(float(v) for v in s_max)
    if len(s_max) != 3 or not all(v > 0 and math.isfinite(v) for v in s_max):
        raise ValueError(f"install: s_max = {s_max!r} must be 3 speeds > 0 "
                         "(Move m/s, Slide rad/s, Lift m/s)")
    x0, y0, th0 = forward(q0, DEFAULT)
    y_slid = y0 + 2 * DEFAULT.delta_y * (1.0 - math.cos(th0))
    rows: list = [(0.0, Mode.MOVE, 0.0, 1.0)]
    t = pause / 2
    t = _stroke(t, Mode.MOVE, rail_x - x0, s_max[0], ramp, pause, rows)
    t = _stroke(t, Mode.SLIDE, -th0, s_max[1], ramp, pause, rows)
    t = _stroke(t, Mode.LIFT, seat_y - y_slid, s_max[2], ramp, pause, rows)
    rows.append((t, Mode.HOLD, 0.0, 1.0))
    # drop duplicate instants: a stroke starts where the previous pause row left off
    clean = []
    for r in rows:
        if clean and r[0] <= clean[-1][0]:
            continue
        clean.append(r)
    profile = Profile.from_rows(clean, source="<install>")
    stop = t + pause if stop_time is None else float(stop_time)
    targets = {"rail_x": float(rail_x), "seat_y": float(seat_y), "theta": 0.0,
               "slide_y": y_slid}
    return Scenario("install", q0, profile, s_max, float(payload), stop, float(step),
                    _h_int(step, h_int), targets, setpoint_mode=int(setpoint_mode))


def operator(q0=INSTALL_Q0, payload=DEFAULT.m3, s_max=FULL_STICK_S_MAX, step=STEP,
             rail_x=INSTALL_RAIL_X, seat_y=INSTALL_SEAT_Y, reaction_delay=REACTION_DELAY,
             stop_time: float | None = None, h_int: float | None = None,
             setpoint_mode: int = HELD) -> Scenario:
    """Fig. 5's install with an operator in the loop (:mod:`wallmo.operation.operator`) at full stick speeds;
    by default the run lasts half the open-loop install's time."""
    base = install(q0, payload, s_max, step, rail_x, seat_y, h_int=h_int, setpoint_mode=setpoint_mode)
    stop = install().stop_time / 2 if stop_time is None else float(stop_time)
    rest = Profile.from_rows([(0.0, 1, 0.0, 1.0), (stop, 1, 0.0, 1.0)], source="<operator at rest>")
    Operator(rail_x, seat_y, base.s_max, reaction_delay)        # refuses bad values now
    return base.with_changes(name="operator", profile=rest, stop_time=stop,
                             operator=OperatorTask(float(rail_x), float(seat_y), float(reaction_delay)))


#: Scenario builders by name; each takes the scenario's parameters as keywords.
BUILDERS: dict[str, Callable[..., Scenario]] = {
    "hold": hold, "lift": lift, "slide": slide, "move": move, "install": install,
    "operator": operator}
#: Scenario ids of the joystick FMU (0 = the profile in profile_file).
SCENARIO_IDS = {1: "lift", 2: "slide", 3: "move", 4: "install", 5: "operator"}
#: The joystick FMU's id of each scenario it plays by id (SCENARIO_IDS read the other way).
SCENARIO_ID = {name: i for i, name in SCENARIO_IDS.items()}
#: The scenario a bare run means.
DEFAULT_SCENARIO = "install"


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _numbers(n: int, positive: bool = False) -> Callable[[Any], bool]:
    def ok(v: Any) -> bool:
        return (hasattr(v, "__len__") and not isinstance(v, (str, bytes, dict)) and len(v) == n and all(_is_number(x) for x in v)
                and (not positive or all(x > 0 for x in v)))
    return ok


def _number(lo: float = -math.inf, hi: float = math.inf, above: bool = False) -> Callable[[Any], bool]:
    return lambda v: _is_number(v) and (v > lo if above else v >= lo) and v <= hi


#: What each scenario parameter may be: (the allowed values, in words; the check).  "NAME[]"
#: is the rule of a builder whose default for NAME is a list (install's s_max: one per primitive).
PARAMETER_RULES: dict[str, tuple[str, Callable[[Any], bool]]] = {
    "q0": ("3 numbers [rad, m, rad], e.g. [1.1, 0.8, 0.4708]", _numbers(3)),
    "payload": ("a number [kg]", _number()),
    "s_max": ("a number > 0 [m/s or rad/s]", _number(0.0, above=True)),
    "s_max[]": ("3 numbers > 0 [Move m/s, Slide rad/s, Lift m/s], e.g. [0.1, 0.1, 0.05]",
                _numbers(3, positive=True)),
    "step": ("a number > 0 [s]", _number(0.0, above=True)),
    "stop_time": ("a number > 0 [s]", _number(0.0, above=True)),
    "h_int": (f"a number in [{H_INT_MIN:g}, {H_INT_MAX:g}] [s]", _number(H_INT_MIN, H_INT_MAX)),
    "ramp": ("a number > 0 [s]", _number(0.0, above=True)),
    "alpha": ("a number in [-1, 1]", _number(-1.0, 1.0)),
    "knob": ("a number in [0, 1]", _number(0.0, 1.0)),
    "hold": ("a number >= 0 [s], or null (the stick stays deflected)",
             lambda v: v is None or _number(0.0)(v)),
    "rail_x": ("a number [m]", _number()),
    "seat_y": ("a number [m]", _number()),
    "pause": ("a number >= 0 [s]", _number(0.0)),
    "setpoint_mode": ("a drive setpoint mode: " + ", ".join(f"{i} ({c.name})" for i, c in SETPOINT_MODES.items()),
                      lambda v: isinstance(v, int) and not isinstance(v, bool) and v in SETPOINT_MODES),
    "reaction_delay": (f"a number in [0, {REACTION_DELAY_MAX:g}] [s]", _number(0.0, REACTION_DELAY_MAX)),
}


def steps_problem(n: int, step: float, stop_time: float) -> str | None:
    """Why a run of ``n`` steps of ``step`` [s] to ``stop_time`` [s] is refused (more than
    :data:`MAX_STEPS`), or None."""
    if n <= MAX_STEPS:
        return None
    return (f"stop time {stop_time:g} s is {n:.3g} steps of {step:g} s, more than the {MAX_STEPS:,} "
            f"a run may take ({MAX_STEPS * step:g} s at this step): split the run or take a longer step")


def defaults(name: str) -> dict[str, Any]:
    """Each parameter of scenario ``name`` and its default value: where the builder's default
    is None because the value follows from the others (h_int: min(step, 1 ms); stop_time:
    the end of install's strokes, at its nearest step; a single primitive's s_max: its own
    speed), the value the
    scenario takes with every other default; None where None is itself the setting (hold:
    the stick stays deflected) or has no meaning (the s_max of mode 0)."""
    builder = BUILDERS[name]
    sc = builder()
    out = {}
    for key, p in inspect.signature(builder).parameters.items():
        value = p.default
        if value is None and key == "h_int":
            value = sc.h_int
        elif value is None and key == "stop_time":     # as a run takes it: at its nearest step
            value = round(sc.n_steps * sc.step, 12)
        elif value is None and key == "s_max" and getattr(builder, "mode", 0):
            value = sc.s_max[builder.mode - 1]
        out[key] = value
    return out


def parameter_problem(name: str, key: str, value: Any) -> str | None:
    """Why ``value`` is not allowed for parameter ``key`` of scenario ``name`` (None if it is)."""
    default = inspect.signature(BUILDERS[name]).parameters[key].default
    listed = isinstance(default, (list, tuple)) and key + "[]" in PARAMETER_RULES
    rule = PARAMETER_RULES.get(key + "[]" if listed else key)
    if rule is None or rule[1](value):
        return None
    return f"scenario {name!r}: {key} = {value!r} is not allowed; need {rule[0]}"


def get(name: str, **params: Any) -> Scenario:
    """The scenario ``name`` with its parameters changed by ``params`` (ValueError naming the
    parameter, its value and what is allowed if one is not allowed)."""
    try:
        builder = BUILDERS[name]
    except KeyError:
        raise ValueError(f"unknown scenario {name!r}; known: {', '.join(BUILDERS)}") from None
    allowed = [k for k in inspect.signature(builder).parameters]
    unknown = [k for k in params if k not in allowed]
    if unknown:
        raise ValueError(f"scenario {name!r} has no parameter(s) {', '.join(unknown)}; "
                         f"known: {', '.join(allowed)}")
    for key, value in params.items():
        problem = parameter_problem(name, key, value)
        if problem:
            raise ValueError(problem)
    try:
        return builder(**params)
    except TypeError as e:   # a value of the wrong kind, e.g. q0=3 or s_max="fast"
        raise ValueError(f"scenario {name!r}: a parameter has a value of the wrong type "
                         f"({', '.join(f'{k}={v!r}' for k, v in params.items())}): {e}") from None
