"""WallMoJoystick: FMI 2.0 co-simulation slave: an operator's joystick.

Either it plays back a profile (columns time, mode, alpha, knob: one of the
core's scenarios or a CSV file): at the end of ``do_step(t, h)`` the outputs
are the profile sampled at t + h (alpha and knob interpolated linearly, mode
piecewise constant); after initialisation they are the profile at the start
time.  Or (scenario ``operator``) an operator in the loop works it
(``wallmo.operation.operator``): watching the panel pose on the inputs x, y, theta
(those of the first step, which a master may send before its first exchange,
are not used) with the reaction delay ``reaction_delay``, they push the stick
for Move, Slide and Lift until the panel is at ``rail_x``, vertical and at
``seat_y``.  The profile scenarios ignore the pose inputs.
"""
from __future__ import annotations

from pathlib import Path

from wallmo_fmu_support import end_of_slave_file, Var, WallMoSlave  # bundled under a private name by build_fmus.py

FMU_TAG = "joystick"
#: The core modules this slave uses, as ``core.<name>``: the build bundles them and what they
#: import, nothing else (neither the plant nor the controller), and refuses a use not listed here.
CORE_MODULES = ("control.primitives", "operation.joystick", "operation.operator", "operation.scenarios", "signals")
#: CSV in the FMU's resources used when scenario = 0 and profile_file is empty
#: (written by build_fmus.embed_profile into a per-run copy of the FMU).
DEFAULT_PROFILE = "default_profile.csv"


def variables(core) -> tuple[Var, ...]:
    """WallMoJoystick's interface; scenario ids come from the core."""
    ids = core.operation.scenarios.SCENARIO_IDS
    names = ", ".join(f"{k} {v}" for k, v in sorted(ids.items()))
    modes = ", ".join(f"{int(m)} {m.label}" for m in core.control.primitives.Mode)
    units = core.signals.UNITS
    return (
        Var("scenario", "Integer", "parameter", f"Profile to play: {names}, 0 the CSV in profile_file "
            f"(or, if that is empty, the CSV embedded in the FMU)", None, 0, max(ids)),
        Var("profile_file", "String", "parameter", "Path of a CSV with columns time, mode, alpha, knob "
            "(used when scenario = 0)"),
        Var("rail_x", "Real", "parameter", "Operator's target: x of the rails' centre line at the panel "
            "top (Move)", "m"),
        Var("seat_y", "Real", "parameter", "Operator's target: y of the panel top seated in the bottom "
            "rail (Lift)", "m"),
        Var("reaction_delay", "Real", "parameter", "Operator's reaction delay: they act on the pose they "
            "saw this long ago", "s", 0.0, core.operation.operator.REACTION_DELAY_MAX),
        Var("s_max_move", "Real", "parameter", "Path speed at full stick in Move that the operator "
            "expects (the controller's s_max_move)", "m/s", 0.0),
        Var("s_max_slide", "Real", "parameter", "Path speed at full stick in Slide that the operator "
            "expects (the controller's s_max_slide)", "rad/s", 0.0),
        Var("s_max_lift", "Real", "parameter", "Path speed at full stick in Lift that the operator "
            "expects (the controller's s_max_lift)", "m/s", 0.0),
        Var("x", "Real", "input", "Panel top x the operator sees (the plant's x; used by the operator)", "m"),
        Var("y", "Real", "input", "Panel top y the operator sees (the plant's y; used by the operator)", "m"),
        Var("theta", "Real", "input", "Panel angle the operator sees, 0 vertical (the plant's theta; used "
            "by the operator)", "rad"),
        Var("mode", "Integer", "output", f"Joystick mode: {modes}", None,
            int(min(core.control.primitives.Mode)), int(max(core.control.primitives.Mode))),
        Var("alpha", "Real", "output", "Joystick deflection in [-1, 1]", units["alpha"], -1.0, 1.0),
        Var("knob", "Real", "output", "Speed knob in [0, 1]", units["knob"], 0.0, 1.0),
    )


def initial_dependencies(core) -> dict[str, tuple[str, ...]]:
    """Outputs computed at initialisation (FMI initial="calculated"), with the parameters they
    depend on: the profile sampled at the start time."""
    return {name: ("scenario", "profile_file") for name in ("mode", "alpha", "knob")}


def _operator_defaults(core) -> dict:
    """The joystick's operator parameters: the operator scenario's values."""
    sc = core.operation.scenarios.get("operator")
    return {"rail_x": sc.operator.rail_x, "seat_y": sc.operator.seat_y,
            "reaction_delay": sc.operator.delay, "s_max_move": sc.s_max[0],
            "s_max_slide": sc.s_max[1], "s_max_lift": sc.s_max[2]}


class WallMoJoystick(WallMoSlave):
    """Operator joystick: plays back a time profile of (mode, alpha, knob)."""

    author = "wallmo project"
    description = "WallMo joystick: operator profile playback (mode, deflection, speed knob)"

    def __init__(self, **kwargs):
        super().__init__(FMU_TAG, variables, **kwargs)     # sets scenario: the default scenario's id
        self._embedded = Path(self.resources) / DEFAULT_PROFILE
        if self._embedded.is_file():
            self.scenario = 0
        self.profile_file = ""
        for name, value in _operator_defaults(self._core).items():
            setattr(self, name, float(value))
        self.x = self.y = self.theta = 0.0
        self._start_time = 0.0
        self._declare()

    def _make(self):
        """The profile selected by the parameters (raises ValueError naming the problem)."""
        n = int(self.scenario)
        if n != 0:
            ids = self._core.operation.scenarios.SCENARIO_IDS
            if n not in ids:
                raise ValueError(f"scenario = {n} is not one of {sorted(ids)} or 0")
            sc = self._core.operation.scenarios.get(ids[n])
            if sc.operator is None:
                return sc.profile
            return self._core.operation.operator.Operator(
                self.rail_x, self.seat_y, (self.s_max_move, self.s_max_slide, self.s_max_lift),
                self.reaction_delay)
        path = str(self.profile_file).strip()
        if not path:
            if not self._embedded.is_file():
                raise ValueError("scenario = 0 needs profile_file (this FMU has no embedded profile)")
            path = str(self._embedded)
        return self._core.operation.joystick.Profile.from_csv(path)

    def _publish(self, stick, shown=None) -> None:
        """Show the stick ``shown`` (mode, alpha, knob); by default the stick at the start time."""
        mode, alpha, knob = stick.start(self._start_time) if shown is None else shown
        self.mode, self.alpha, self.knob = int(mode), float(alpha), float(knob)

    def _advance(self, current_time: float, step_size: float) -> None:
        shown = self._model.step(current_time, step_size, (self.x, self.y, self.theta))
        self._publish(self._model, shown)

    def setup_experiment(self, start_time: float, stop_time=None, tolerance=None):
        self._start_time = float(start_time)

    def _get_fmu_state(self):
        state = {**super()._get_fmu_state(), "_start_time": self._start_time}
        if hasattr(self._model, "get_state"):       # the operator remembers what they saw and did
            state["_core_state"] = list(self._model.get_state())
        return state

    def _restore_hidden(self, hidden) -> None:
        if hidden is not None:
            self._model.set_state(hidden)


end_of_slave_file(locals(), globals(), "WallMoJoystick")   # see wallmo_fmu_support.SlaveClass
