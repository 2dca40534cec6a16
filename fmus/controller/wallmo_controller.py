"""WallMoController: FMI 2.0 co-simulation slave over ``wallmo.control.controller.Controller``.

Turns the operator's joystick (mode, alpha, knob) and the measured joint state
into joint-speed references qd_ref1..3 (path generator + operational-space
P control, paper Sections 4-5).  It holds (qd_ref = 0) until it has seen a
valid plant state, so the 0.0 inputs a master sends before its first exchange
are harmless.  Defaults give the install scenario (the build writes them into the FMU's
resources).
"""
from __future__ import annotations

from wallmo_fmu_support import CoreStateSlave, end_of_slave_file, log_warning, per_joint, Var  # bundled under a private name by build_fmus.py

FMU_TAG = "controller"
#: The core modules this slave uses, as ``core.<name>``: the build bundles them and what they
#: import, nothing else (no joystick, operator or scenarios), and refuses a use not listed here.
CORE_MODULES = ("control.controller", "control.prediction", "control.primitives", "control.strategies", "robot.drives", "robot.params", "signals")


def variables(core) -> tuple[Var, ...]:
    """WallMoController's interface; ranges come from the core."""
    strategies = core.control.strategies.STRATEGIES
    modes = core.control.primitives.Mode
    p = core.robot.params
    units = core.signals.UNITS
    names = ", ".join(f"{k} {cls.name}" for k, cls in sorted(strategies.items()))
    mode_names = ", ".join(f"{int(m)} {m.label}" for m in modes)
    out = [
        Var("strategy", "Integer", "parameter", f"Control strategy: {names}", None,
            min(strategies), max(strategies)),
        Var("s_max_move", "Real", "parameter", "Top path speed in Move (knob = 1)", "m/s", 0.0),
        Var("s_max_slide", "Real", "parameter", "Top path speed in Slide (knob = 1)", "rad/s", 0.0),
        Var("s_max_lift", "Real", "parameter", "Top path speed in Lift (knob = 1)", "m/s", 0.0),
        Var("Kp_x", "Real", "parameter", "Operational-space P gain on x", "1/s", 0.0),
        Var("Kp_y", "Real", "parameter", "Operational-space P gain on y", "1/s", 0.0),
        Var("Kp_theta", "Real", "parameter", "Operational-space P gain on theta", "1/s", 0.0),
        Var("delay_steps", "Integer", "parameter",
            "Exchange delay compensated, in communication steps from a measurement to the start of "
            f"the hold of the reference computed from it: {core.control.prediction.JACOBI_DELAY} under "
            "Jacobi coupling (fmpy, libcosim), 0 under Gauss-Seidel", None, 0, core.control.prediction.MAX_DELAY),
        Var("mode", "Integer", "input", f"Joystick mode: {mode_names}", None, int(min(modes)), int(max(modes))),
        Var("alpha", "Real", "input", "Joystick deflection (sign = direction along the path)", units["alpha"],
            -1.0, 1.0),
        Var("knob", "Real", "input", "Speed knob, scales the top path speed", units["knob"], 0.0, 1.0),
    ]
    out += per_joint(core, "q{i}", "Real", "input", "Measured position of joint {joint}", p.JOINT_UNITS)
    out += per_joint(core, "qd{i}", "Real", "input", "Measured speed of joint {joint}", p.JOINT_SPEED_UNITS)
    out += per_joint(core, "tau{i}", "Real", "input", "Applied drive effort of joint {joint}",
                     p.JOINT_EFFORT_UNITS)
    out += per_joint(core, "sat{i}", "Boolean", "input", "True while the drive of joint {joint} is at its limit")
    out += per_joint(core, "qd_ref{i}", "Real", "output", "Speed reference of joint {joint}", p.JOINT_SPEED_UNITS)
    out += [
        Var("s", "Real", "output", "Path parameter (distance along the path: m in Move/Lift, rad in Slide)",
            units["s"]),
        Var("s_dot", "Real", "output", "Path speed ds/dt (m/s in Move/Lift, rad/s in Slide)", units["s_dot"]),
        Var("x_ref", "Real", "output", "Reference tool x", "m"),
        Var("y_ref", "Real", "output", "Reference tool y", "m"),
        Var("theta_ref", "Real", "output", "Reference panel angle", "rad"),
        Var("lead", "Integer", "output", "Who limits the path speed: 0 joystick, 1-3 the joint that leads"),
        # last, so that the value references of the variables before it stay as they were
        Var("setpoint_mode", "Integer", "parameter", "Setpoint mode of the drives commanded (the plant's "
            "setpoint_mode): " + ", ".join(f"{i} {cls.name}" for i, cls in sorted(core.robot.drives.SETPOINT_MODES.items()))
            + "; for interpolating drives each reference is sent half a step ahead (extrapolated from the "
            "last two), where the drive's ramp has its mean", None,
            min(core.robot.drives.SETPOINT_MODES), max(core.robot.drives.SETPOINT_MODES)),
    ]
    return tuple(out)


class WallMoController(CoreStateSlave):
    """WallMo path generator and operational-space controller."""

    author = "wallmo project"
    description = "WallMo controller: joystick path generator with joint-speed references"

    def __init__(self, **kwargs):
        # sets the parameters s_max_move, s_max_slide, s_max_lift, setpoint_mode: the default scenario's
        super().__init__(FMU_TAG, variables, **kwargs)
        self._inputs = self._core.control.controller.Inputs   # (mode, alpha, knob, q, qd, tau, sat)
        self.strategy = 0
        self.Kp_x, self.Kp_y, self.Kp_theta = (float(v) for v in self._core.robot.params.DEFAULT.kp_os)
        self.delay_steps = self._core.control.prediction.JACOBI_DELAY
        self.mode = 0
        self.alpha = self.knob = 0.0
        self.q1 = self.q2 = self.q3 = 0.0
        self.qd1 = self.qd2 = self.qd3 = 0.0
        self.tau1 = self.tau2 = self.tau3 = 0.0
        self.sat1 = self.sat2 = self.sat3 = False
        self._declare()

    def _make(self):
        """A core Controller from the current parameter values (raises ValueError on bad ones)."""
        return self._core.control.controller.Controller(
            strategy=int(self.strategy),
            s_max=(self.s_max_move, self.s_max_slide, self.s_max_lift),
            kp=(self.Kp_x, self.Kp_y, self.Kp_theta), delay=int(self.delay_steps),
            setpoint_mode=int(self.setpoint_mode))

    def _publish(self, ctrl) -> None:
        """Copy the controller's outputs to the output attributes."""
        qd_ref = ctrl.qd_ref
        self.qd_ref1, self.qd_ref2, self.qd_ref3 = float(qd_ref[0]), float(qd_ref[1]), float(qd_ref[2])
        self.s, self.s_dot = float(ctrl.s), float(ctrl.s_dot)
        self.x_ref, self.y_ref, self.theta_ref = float(ctrl.x_ref), float(ctrl.y_ref), float(ctrl.theta_ref)
        self.lead = int(ctrl.lead)

    def _advance(self, current_time: float, step_size: float) -> None:
        u = self._inputs(int(self.mode), self.alpha, self.knob, (self.q1, self.q2, self.q3),
                         (self.qd1, self.qd2, self.qd3), (self.tau1, self.tau2, self.tau3),
                         (self.sat1, self.sat2, self.sat3))
        self._model.step(current_time, step_size, u)
        self._publish(self._model)
        if self._model.warning:         # e.g. a law made for a fixed step meets a varying one
            log_warning(self, self._model.warning)


end_of_slave_file(locals(), globals(), "WallMoController")   # see wallmo_fmu_support.SlaveClass
