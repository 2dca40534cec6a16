"""Reference generation and operational-space control (paper Section 5), sampled.

Stepped once per control period h [s] on the measurements of the previous
period (:class:`Inputs`); its output, the joint speed reference qd_ref, is
held by the plant over the next period.  The law works on the joint state
predicted for the time that output acts (:mod:`wallmo.control.prediction`), so that
the exchange delay does not put the arm off its path.  How the path parameter s advances is
the strategy's (:mod:`wallmo.control.strategies`); the rest is shared: the primitive
latched at a mode change, mode 0 holding its pose, the operational-space law
qd_ref = J(q)^-1 (xd_ref + P (x_ref - K(q))) and the start-up hold.  The
readings of the paper and the start-up rules are in docs/core.md ("Controller").
"""
from __future__ import annotations

import math
from typing import Sequence

from ..robot.drives import HELD
from ..robot.kinematics import forward, solve_jacobian
from ..robot.params import DEFAULT, RobotParams
from ..robot.state import Field, Stateful
from .payload import PayloadEstimate
from .prediction import JACOBI_DELAY, Predictor
from .primitives import BY_MODE, OPERATOR_S_MAX
from .strategies import STRATEGIES, Inputs, Strategy

#: Strategy names and their ids in the controller FMU, by id (the classes: wallmo.control.strategies.STRATEGIES).
STRATEGY_IDS = {cls.name: i for i, cls in STRATEGIES.items()}
#: Relative change of the communication step that counts as a varying step (a master's
#: round-off in t_next - t does not).
STEP_CHANGE = 1e-6

__all__ = ["Controller", "Inputs", "STRATEGY_IDS",
           "strategy_name", "valid_plant_state"]


def strategy_name(strategy: int | str) -> str:
    """Canonical strategy name for an id (0, 1, 2) or a name; ValueError otherwise."""
    if isinstance(strategy, str) and strategy in STRATEGY_IDS:
        return strategy
    if isinstance(strategy, (int,)) and not isinstance(strategy, bool) and strategy in STRATEGIES:
        return STRATEGIES[strategy].name
    raise ValueError(f"unknown strategy {strategy!r}; allowed: "
                     + ", ".join(f"{i} ({n})" for n, i in STRATEGY_IDS.items()))


def valid_plant_state(q: Sequence[float], qd: Sequence[float], p: RobotParams = DEFAULT,
                      tol: float = 1e-9) -> bool:
    """Whether (q, qd) is a plausible measurement: finite, q inside Table 3's ranges."""
    isfinite, lo, hi = math.isfinite, p.q_min, p.q_max
    for i in (0, 1, 2):
        qi = q[i]
        if not (isfinite(qi) and isfinite(qd[i])):
            return False
        if qi < lo[i] - tol or qi > hi[i] + tol:
            return False
    return True


class Controller(Stateful):
    """Path generator + operational-space controller for one of the strategies.

    Args:
        strategy: a name or id of :data:`STRATEGY_IDS`: "nominal" (0), "paper" (1) or "robust" (2),
            or a Strategy object (a law outside that table, made with the same params and delay,
            e.g. a path-speed profile planned offline).
        s_max: maximum path speeds (Move [m/s], Slide [rad/s], Lift [m/s]).
        kp: operational-space gains P = diag(kp) [1/s]; default Table 5.
        params: kinematic parameters (the controller uses no dynamics).
        delay: the master's exchange delay [steps] that the controller compensates
            (:mod:`wallmo.control.prediction`): from a measurement to the start of the hold of the
            reference computed from it, 1 under Jacobi coupling (fmpy, libcosim), 0 under
            Gauss-Seidel; None acts on the measurements as they are (no compensation).
        setpoint_mode: the setpoint mode of the drives commanded (the plant's,
            :data:`wallmo.robot.drives.SETPOINT_MODES`), which the compensation allows for.

    Outputs after :meth:`step`: ``qd_ref`` (3-tuple [rad/s, m/s, rad/s]),
    ``s``, ``s_dot``, ``x_ref``, ``y_ref``, ``theta_ref``, ``lead`` (0 the
    joystick leads, 1-3 the joint that leads), ``mode``; ``warning``: a message for the
    user the step raised, once (the strategy's ``fixed_step_only`` when the step first varies),
    else None.
    """

    #: the step count, the primitive (mode, start pose, s, s_dot, lead), the last outputs, the last
    #: step and whether the step has varied, and whatever the strategy keeps
    STATE = (Field("steps", int), Field("started", bool), Field("mode", int), Field("xe0", float, 3),
             Field("s"), Field("s_dot"), Field("lead", int), Field("qd_ref", float, 3),
             Field("x_ref"), Field("y_ref"), Field("theta_ref"), Field("h_last"), Field("step_varied", bool),
             Field("predictor", Predictor), Field("payload", PayloadEstimate), Field("strategy", Strategy))

    def __init__(self, strategy: int | str | Strategy = "nominal", s_max: Sequence[float] = OPERATOR_S_MAX,
                 kp: Sequence[float] | None = None, params: RobotParams = DEFAULT,
                 delay: int | None = JACOBI_DELAY, setpoint_mode: int | str = HELD):
        if not isinstance(strategy, Strategy):
            strategy_name(strategy)         # ValueError for an unknown name or id, before the rest
        s_max = tuple(float(v) for v in s_max)
        if len(s_max) != 3 or not all(math.isfinite(v) and v >= 0 for v in s_max):
            raise ValueError(f"s_max = {s_max!r} must be 3 finite speeds >= 0 "
                             "(Move m/s, Slide rad/s, Lift m/s)")
        self.s_max = s_max
        kp = tuple(float(v) for v in (params.kp_os if kp is None else kp))
        if len(kp) != 3 or not all(math.isfinite(v) and v >= 0 for v in kp):
            raise ValueError(f"kp = {kp!r} must be 3 finite gains >= 0 1/s")
        self.kp = kp
        self.p = params
        self.compensate = delay is not None
        self.delay = JACOBI_DELAY if delay is None else delay
        self.predictor = Predictor(self.delay, params, setpoint_mode)
        #: the payload interval identified from the measured efforts at rest
        self.payload = PayloadEstimate(params)
        self.strategy: Strategy = (strategy if isinstance(strategy, Strategy) else
                                   STRATEGIES[STRATEGY_IDS[strategy_name(strategy)]](params, self.delay))
        self.reset()

    def reset(self) -> None:
        """Back to the state before the first step."""
        self.steps = 0
        self.started = False
        self.mode = 0
        self.xe0 = (0.0, 0.0, 0.0)
        self.s = 0.0
        self.s_dot = 0.0
        self.lead = 0
        self.qd_ref = (0.0, 0.0, 0.0)
        self.x_ref = self.y_ref = self.theta_ref = 0.0
        self.h_last = 0.0
        self.step_varied = False
        self.warning: str | None = None
        self.predictor.reset()
        self.payload.reset()
        self.strategy.reset()

    def step(self, t: float, h: float, u: Inputs) -> None:
        """One control period of length h [s] on the inputs ``u`` measured at time t [s]."""
        self.steps += 1
        self._watch_step(t, h)
        if self.steps == 1 or not valid_plant_state(u.q, u.qd, self.p):
            # Before the first exchange, or a measurement no healthy plant gives: hold still.
            self.qd_ref = (0.0, 0.0, 0.0)
            self.s_dot = 0.0
            self.predictor.reset()
            return
        mode, alpha, knob, q, qd, tau, sat = u[:7]
        self.payload.observe(q, qd, tau, sat, h)
        if not self.compensate:
            self._law(h, Inputs(mode, alpha, knob, q, qd, tau, sat, self.payload.interval))
            return
        # the law works on the state predicted for the time its output acts
        q, qd = self.predictor.predict(q, qd, sat, h)
        self._law(h, Inputs(mode, alpha, knob, q, qd, tau, sat, self.payload.interval))
        self.qd_ref = self.predictor.reference(self.qd_ref)

    def _watch_step(self, t: float, h: float) -> None:
        """Set ``warning`` at the first step (at t [s], of h [s]) whose length differs from the
        one before, if the strategy holds only at a fixed step; clear it at every other step."""
        self.warning = None
        why = self.strategy.fixed_step_only
        if (why and not self.step_varied and self.h_last > 0.0
                and abs(h - self.h_last) > STEP_CHANGE * self.h_last):
            self.step_varied = True
            self.warning = (f"the {self.strategy.name} strategy is made for a fixed communication step, "
                            f"and it changed from {self.h_last:g} s to {h:g} s at t = {t:g} s: {why}")
        self.h_last = h

    def _law(self, h: float, u: Inputs) -> None:
        """The primitive, the strategy's path and the operational-space law on the joint state
        in ``u``; sets qd_ref to the joint speeds asked for."""
        q = u.q
        pose = forward(q, self.p)
        mode, alpha = int(u.mode), u.alpha
        if not self.started or mode != self.mode:
            if self.strategy.rests_before_mode_change and self.started and self.s_dot != 0.0:
                mode, alpha = self.mode, 0.0     # bring the moving primitive to rest first
            else:
                self.started = True
                self.mode = mode
                self.xe0 = pose
                self.s = 0.0
                self.s_dot = 0.0
                self.lead = 0
                self.strategy.reset()
        prim = BY_MODE.get(mode)
        if prim is None:            # hold the latched pose
            self.s_dot = 0.0
            self.lead = 0
            self._track(self.xe0, (0.0, 0.0, 0.0), pose, q)
            return
        sd0 = alpha * u.knob * self.s_max[mode - 1]
        path = self.strategy.path_step(prim, self.xe0, self.s, self.s_dot, sd0, h, u)
        lead, s, sd = path.lead, path.s, path.s_dot
        self.lead, self.s, self.s_dot = lead, s, sd
        tangent = prim.tangent(s, self.xe0, self.p)
        x_ref = prim.pose(s, self.xe0, self.p)
        self._track(x_ref, (tangent[0] * sd, tangent[1] * sd, tangent[2] * sd), pose, q, tangent,
                    path.k_normal)
        if lead and path.lead_s_dot is not None:
            # The leader is asked for its own path speed (the paper's: the joystick's).
            err = [self.kp[k] * (x_ref[k] - pose[k]) for k in range(3)]
            qd_lead = solve_jacobian(q, tuple(tangent[k] * path.lead_s_dot + err[k] for k in range(3)),
                                     self.p)
            ref = list(self.qd_ref)
            ref[lead - 1] = qd_lead[lead - 1]
            self.qd_ref = tuple(ref)

    def _track(self, x_ref, xd_ref, pose, q, tangent=None, k_normal: float = 0.0) -> None:
        """Operational-space law qd_ref = J^-1 (xd_ref + P (x_ref - K(q)) + K_n e_n).

        e_n is the part of the pose error x_ref - K(q) across the path (normal
        to ``tangent``, with theta weighted by delta_y, the panel's length);
        K_n = ``k_normal`` [1/s], 0 except in the robust strategy's recovery.
        """
        self.x_ref, self.y_ref, self.theta_ref = x_ref
        e = (x_ref[0] - pose[0], x_ref[1] - pose[1], x_ref[2] - pose[2])
        kp = self.kp
        v = [xd_ref[0] + kp[0] * e[0], xd_ref[1] + kp[1] * e[1], xd_ref[2] + kp[2] * e[2]]
        if k_normal:
            w = (1.0, 1.0, self.p.delta_y ** 2)
            et = (sum(w[k] * e[k] * tangent[k] for k in range(3))
                  / sum(w[k] * tangent[k] * tangent[k] for k in range(3)))
            for k in range(3):
                v[k] += k_normal * (e[k] - et * tangent[k])
        self.qd_ref = solve_jacobian(q, tuple(v), self.p)
