"""Reference generation and operational-space control (paper Section 5), sampled.

Stepped once per control period h [s] on the measurements of the previous
period (q, qd, tau and the drives' saturation flags); its output, the joint
speed reference qd_ref, is held by the plant over the next period.

Nominal (Fig. 6): s_dot = alpha * knob * s_max, s integrates s_dot,
x_ref = beta(s, x_e0), xd_ref = d beta/ds * s_dot.

Operational space (Fig. 7): qd_ref = J(q)^-1 (xd_ref + P (x_ref - K(q))).

Paper (eqs. 6-10): the leader i* is the slowest, in the commanded direction,
of the joystick (i = 0) and the saturated joints that move along the path
(eq. 6 is stated for alpha >= 0; for alpha < 0 it is mirrored: the slowest
is the one with the largest s_dot).  While a joint leads, s = gamma_i*(q_i*)
and s_dot = d gamma/dq * qd_i* (eqs. 8, 10 with t* = t).  Otherwise s
integrates alpha * knob * s_max from its current value: this is our reading
of eq. 8 when a joint is saturated but the joystick is the slower (eq. 8 is
undefined there; continuing from the current s keeps s continuous).
Fig. 10 drives the leader at its torque limit; our drives are speed
controlled, so the leader is commanded the speed the joystick asks for,
which it cannot reach, and stays at its limit.

Robust (strategy 2, :mod:`wallmo.pathspeed`): the path speed follows the
joystick, but its rate of change is bounded so that no drive is asked for
more effort than it has; the bounds come from the path dynamics identified
online from the measured efforts.  s integrates the resulting s_dot, so no
position is slaved to a measurement.  While a drive has saturated anyway the
pose error across the path is corrected with a higher gain.  A mode change
waits until the path has come to rest, so a primitive never ends while the
panel still moves along it.

A mode change starts a new primitive: s = 0 and x_e0 is latched from the
measured pose.  Mode 0 holds the pose latched when it was entered.

Start-up: FMI masters disagree on what inputs hold before the first
exchange (fmpy: 0.0; libcosim: the initialised outputs).  The controller
therefore ignores the inputs of its first step, and thereafter holds
(qd_ref = 0) until it sees a valid plant state (finite, within the joint
ranges), so the result is the same under every master.
"""
from __future__ import annotations

import math
from typing import Sequence

from .kinematics import forward, solve_jacobian
from .limits import guard_path
from .params import DEFAULT, RobotParams
from .pathspeed import RobustPathSpeed
from .primitives import BY_MODE, gamma

#: Strategy ids of the controller FMU.
STRATEGIES = {0: "nominal", 1: "paper", 2: "robust"}
STRATEGY_IDS = {name: i for i, name in STRATEGIES.items()}
MODES = {0: "hold", 1: "move", 2: "slide", 3: "lift"}
MODE_IDS = {name: i for i, name in MODES.items()}


def strategy_name(strategy: int | str) -> str:
    """Canonical strategy name for an id (0, 1, 2) or a name; ValueError otherwise."""
    if isinstance(strategy, str) and strategy in STRATEGY_IDS:
        return strategy
    if isinstance(strategy, (int,)) and not isinstance(strategy, bool) and strategy in STRATEGIES:
        return STRATEGIES[strategy]
    raise ValueError(f"unknown strategy {strategy!r}; allowed: "
                     + ", ".join(f"{i} ({n})" for i, n in STRATEGIES.items()))


def valid_plant_state(q: Sequence[float], qd: Sequence[float], p: RobotParams = DEFAULT,
                      tol: float = 1e-9) -> bool:
    """Whether (q, qd) is a plausible measurement: finite, q inside Table 3's ranges."""
    for i in range(3):
        if not (math.isfinite(q[i]) and math.isfinite(qd[i])):
            return False
        if q[i] < p.q_min[i] - tol or q[i] > p.q_max[i] + tol:
            return False
    return True


class Controller:
    """Path generator + operational-space controller for one of the strategies.

    Args:
        strategy: "nominal" (0), "paper" (1) or "robust" (2).
        s_max: maximum path speeds (Move [m/s], Slide [rad/s], Lift [m/s]).
        kp: operational-space gains P = diag(kp) [1/s]; default Table 5.
        params: kinematic parameters (the controller uses no dynamics).

    Outputs after :meth:`step`: ``qd_ref`` (3-tuple [rad/s, m/s, rad/s]),
    ``s``, ``s_dot``, ``x_ref``, ``y_ref``, ``theta_ref``, ``lead`` (0 the
    joystick leads, 1-3 the joint that leads), ``mode``.
    """

    def __init__(self, strategy: int | str = "nominal", s_max: Sequence[float] = (0.1, 0.2, 0.5),
                 kp: Sequence[float] | None = None, params: RobotParams = DEFAULT):
        self.strategy = strategy_name(strategy)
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
        self.robust = RobustPathSpeed(params.tau_max)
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
        self.robust.reset()

    def get_state(self) -> tuple:
        """All state, as a tuple of numbers."""
        return (self.steps, int(self.started), self.mode, *self.xe0, self.s, self.s_dot,
                self.lead, *self.qd_ref, self.x_ref, self.y_ref, self.theta_ref,
                *self.robust.get_state())

    def set_state(self, state: Sequence[float]) -> None:
        s = tuple(state)
        self.steps, self.started, self.mode = int(s[0]), bool(s[1]), int(s[2])
        self.xe0 = tuple(float(v) for v in s[3:6])
        self.s, self.s_dot, self.lead = float(s[6]), float(s[7]), int(s[8])
        self.qd_ref = tuple(float(v) for v in s[9:12])
        self.x_ref, self.y_ref, self.theta_ref = (float(v) for v in s[12:15])
        self.robust.set_state(s[15:15 + RobustPathSpeed.STATE_SIZE])

    def step(self, t: float, h: float, mode: int, alpha: float, knob: float,
             q: Sequence[float], qd: Sequence[float], tau: Sequence[float],
             sat: Sequence[int]) -> None:
        """One control period of length h [s] on the measurements at time t [s]."""
        self.steps += 1
        if self.steps == 1 or not valid_plant_state(q, qd, self.p):
            # Before the first exchange, or a measurement no healthy plant gives: hold still.
            self.qd_ref = (0.0, 0.0, 0.0)
            self.s_dot = 0.0
            return
        pose = forward(q, self.p)
        mode = int(mode)
        robust = self.strategy == "robust"
        if not self.started or mode != self.mode:
            if robust and self.started and self.s_dot != 0.0:
                mode, alpha = self.mode, 0.0     # bring the moving primitive to rest first
            else:
                self.started = True
                self.mode = mode
                self.xe0 = pose
                self.s = 0.0
                self.s_dot = 0.0
                self.lead = 0
                self.robust.reset()
        prim = BY_MODE.get(mode)
        if prim is None:            # hold the latched pose
            self.s_dot = 0.0
            self.lead = 0
            self._track(self.xe0, (0.0, 0.0, 0.0), pose, q)
            return
        sd0 = alpha * knob * self.s_max[mode - 1]
        if robust:
            # The workspace guard caps the joystick's demand, which the planner then follows
            # within the drives' efforts (cutting the planner's own speed would step the efforts).
            sd_dem = guard_path(prim, self.s, 0, self.s + sd0 * h, sd0, self.xe0, h, q, self.p, sd0)[2]
            sdd = self.robust.step(sd_dem, self.s_dot, tau, sat, h)
            sd = sd_dem if self.robust.free else self.s_dot + sdd * h
            lead, s = self.robust.lead, self.s + sd * h
        else:
            lead, s, sd = 0, self.s + sd0 * h, sd0
            if self.strategy == "paper" and sd0 != 0.0:
                lead, s, sd = self._paper_leader(prim, q, qd, sat, sd0, s)
        # joint-limit guard (issue 6): s brakes and stops at the workspace boundary (wallmo.limits).
        if robust:      # its demand was guarded above: this is the last resort; lead stays robust's
            s, sd = guard_path(prim, self.s, lead, s, sd, self.xe0, h, q, self.p, 0.0)[1:]
        else:
            lead, s, sd = guard_path(prim, self.s, lead, s, sd, self.xe0, h, q, self.p, sd0)
        self.lead, self.s, self.s_dot = lead, s, sd
        tangent = prim.tangent(s, self.xe0, self.p)
        x_ref = prim.pose(s, self.xe0, self.p)
        k_normal = self.robust.t.k_normal if robust and self.robust.recovering else 0.0
        self._track(x_ref, tuple(c * sd for c in tangent), pose, q, tangent, k_normal)
        if lead and not robust:
            # The leader is asked for the joystick's speed, which it cannot reach.
            err = [self.kp[k] * (x_ref[k] - pose[k]) for k in range(3)]
            qd_joy = solve_jacobian(q, tuple(tangent[k] * sd0 + err[k] for k in range(3)), self.p)
            ref = list(self.qd_ref)
            ref[lead - 1] = qd_joy[lead - 1]
            self.qd_ref = tuple(ref)

    def _paper_leader(self, prim, q, qd, sat, sd0, s_joy):
        """Eqs. 6-10: (lead, s, s_dot) from the saturated joints and the joystick."""
        direction = 1.0 if sd0 > 0 else -1.0
        best = (0, s_joy, sd0)
        for i in range(3):
            if not sat[i]:
                continue
            g = gamma(prim, i, q[i], self.xe0, self.s, self.p)
            if g is None:
                continue
            s_i, dgamma = g
            sd_i = dgamma * qd[i]
            if direction * sd_i < direction * best[2]:
                best = (i + 1, s_i, sd_i)
        return best

    def _track(self, x_ref, xd_ref, pose, q, tangent=None, k_normal: float = 0.0) -> None:
        """Operational-space law qd_ref = J^-1 (xd_ref + P (x_ref - K(q)) + K_n e_n).

        e_n is the part of the pose error x_ref - K(q) across the path (normal
        to ``tangent``, with theta weighted by delta_y, the panel's length);
        K_n = ``k_normal`` [1/s], 0 except in the robust strategy's recovery.
        """
        self.x_ref, self.y_ref, self.theta_ref = x_ref
        e = tuple(x_ref[k] - pose[k] for k in range(3))
        v = [xd_ref[k] + self.kp[k] * e[k] for k in range(3)]
        if k_normal:
            w = (1.0, 1.0, self.p.delta_y ** 2)
            et = (sum(w[k] * e[k] * tangent[k] for k in range(3))
                  / sum(w[k] * tangent[k] * tangent[k] for k in range(3)))
            for k in range(3):
                v[k] += k_normal * (e[k] - et * tangent[k])
        self.qd_ref = solve_jacobian(q, tuple(v), self.p)
