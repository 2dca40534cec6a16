"""The robust strategy: the path speed follows the joystick within every drive's effort limit.

Its rate of change is bounded so that no drive is asked for more effort than
it has; the bounds come from the path dynamics identified online from the
measured efforts (:mod:`wallmo.control.pathspeed`).  s integrates the resulting
s_dot, so no position is slaved to a measurement.  While a drive has
saturated anyway the pose error across the path is corrected with a higher
gain.  A mode change waits until the path has come to rest, so a primitive
never ends while the panel still moves along it.
"""
from __future__ import annotations

from typing import Sequence

from ...robot.params import RobotParams
from ...robot.state import Field
from ..limits import BRAKE_SHARE, guard_path, path_effort_terms
from ..pathspeed import RobustPathSpeed
from ..prediction import JACOBI_DELAY
from ..primitives import Pose, Primitive
from .base import Inputs, PathStep, Strategy

#: Time [s] the demand guard leaves the planner to build up its brake from zero to the guard's
#: budget (measured: 0.01 s left a random Slide 0.47 mm off its path, 0.04 s cost 2 % of the Lift).
DEMAND_RISE = 0.02
#: Share of what a drive has left that the guards budget for braking where the arm model explains
#: its effort (limits.BRAKE_SHARE's 0.8 covers the model's errors unmeasured; docs/mechanisms.md).
SHARE_TRUSTED = 0.95
#: Effort the model does not explain, as a share of the drive's limit, at which the drive's share
#: is back at BRAKE_SHARE (linear in between; heavy Slides near the workspace's edge show 14-26 %
#: when their guard first brakes).
ERROR_TOL = 0.05
#: Time constant [s] of the low-pass filter on that effort: the drives' ringing passes, a sustained
#: error (a saturated neighbour, the pose correction after it) stays.
UNEXPLAINED_TIME = 0.02


class Robust(Strategy):
    """The joystick's path speed, its acceleration planned by :class:`RobustPathSpeed`."""

    name = "robust"
    rests_before_mode_change = True
    #: the planner, the largest path speed the stick has asked for in this primitive, each drive's
    #: effort the arm model does not explain [N.m, N, N.m], the guards' shares and whether they
    #: are held
    STATE = (Field("planner", RobustPathSpeed), Field("top"), Field("unexplained", float, 3),
             Field("shares", float, 3), Field("latched", bool))

    def __init__(self, params: RobotParams, delay: int = JACOBI_DELAY):
        super().__init__(params, delay)
        self.planner = RobustPathSpeed(params.tau_max, delay=delay)

    def reset(self) -> None:
        self.planner.reset()
        self.top = 0.0
        self.unexplained = (0.0, 0.0, 0.0)
        self.shares = (BRAKE_SHARE,) * 3
        self.latched = False

    def _efforts(self, prim: Primitive, xe0: Pose, s: float, s_dot: float,
                 u: Inputs) -> tuple | None:
        """The arm model's effort of each joint at s and s_dot, a sdd + b, at both ends of the
        identified payload interval (friction left out), or None where the path is unreachable.

        Along q(s), r = dq/ds: tau = M r sdd + (M r' + V(q, r)) s_dot^2 + g, the terms the guard
        brakes with (limits.path_effort_terms, one block of three drives per payload end).
        """
        terms = path_effort_terms(prim, xe0, s, self.p, u.payloads)
        if terms is None:
            return None
        sd2 = s_dot * s_dot
        e = [(mr, a_v * sd2 + g) for mr, a_v, g, _ in terms]
        return (e[0], e[3]), (e[1], e[4]), (e[2], e[5])

    def _unexplained(self, model: tuple | None, tau: Sequence[float], h: float) -> None:
        """Update each drive's effort [N.m, N, N.m] that the arm model does not explain, low-passed
        over UNEXPLAINED_TIME: the measured effort's distance from the model's at both ends of the
        payload interval, for the sdd that effort answers."""
        if model is None:
            return
        x = self.planner.sdd[self.planner.delay]
        w = min(1.0, h / UNEXPLAINED_TIME)
        out = []
        for i in range(3):
            (a0, b0), (a1, b1) = model[i]
            e0, e1 = a0 * x + b0, a1 * x + b1
            lo, hi = (e0, e1) if e0 <= e1 else (e1, e0)
            err = max(0.0, tau[i] - hi, lo - tau[i])
            out.append(self.unexplained[i] + w * (err - self.unexplained[i]))
        self.unexplained = tuple(out)

    def _shares(self) -> tuple:
        """Each drive's share of what it has left for the guards' brake: SHARE_TRUSTED where the
        arm model explains its effort, down to BRAKE_SHARE at ERROR_TOL of its limit unexplained."""
        out = []
        for i in range(3):
            f = min(1.0, self.unexplained[i] / (ERROR_TOL * self.p.tau_max[i]))
            out.append(SHARE_TRUSTED - (SHARE_TRUSTED - BRAKE_SHARE) * f)
        return tuple(out)

    def path_step(self, prim: Primitive, xe0: Pose, s: float, s_dot: float, s_dot_stick: float,
                  h: float, u: Inputs) -> PathStep:
        q, p = u.q, self.p
        # The workspace guard caps the joystick's demand, which the planner then follows
        # within the drives' efforts (cutting the planner's own speed would step the efforts).
        # It brakes within the payload interval the controller has identified, and leaves the
        # planner DEMAND_RISE to build up that brake: the planner's jerk limit cannot turn the
        # path's acceleration round within a step, and the last resort below would then clip
        # the path at the full budget, which the drives do not follow.
        # Each drive's share of what it has left is taken from how well the arm model has explained
        # its effort, and held from the step the guard first brakes the demand: a budget that
        # changed while the guard brakes would be a cap that can fall faster than the arm brakes
        # (the brake's own transients would shrink it).
        planner = self.planner
        model = self._efforts(prim, xe0, s, s_dot, u)
        self._unexplained(model, u.tau, h)
        shares = self.shares if self.latched else self._shares()
        sd_dem = guard_path(prim, s_prev=s, lead=0, s=s + s_dot_stick * h, s_dot=s_dot_stick, xe0=xe0,
                            h=h, q=q, p=p, s_dot_stick=s_dot_stick, payloads=u.payloads,
                            rise=DEMAND_RISE, shares=shares)[2]
        if not self.latched and abs(sd_dem) < abs(s_dot_stick):
            self.shares, self.latched = shares, True
        sdd = planner.step(sd_dem, s_dot, u.tau, u.sat, h, model)
        sd = sd_dem if planner.free else s_dot + sdd * h
        # Never faster than the stick has asked for: the planner's jerk limit lands on a steady
        # stick's speed, but a stick released while the path still accelerates would be passed.
        self.top = max(self.top, abs(s_dot_stick))
        sd = min(max(sd, -self.top), self.top)
        lead = planner.lead
        # the demand is guarded already: this is the last resort, and lead stays the planner's
        s_new, sd = guard_path(prim, s_prev=s, lead=lead, s=s + sd * h, s_dot=sd, xe0=xe0, h=h, q=q,
                               p=p, s_dot_stick=0.0, payloads=u.payloads, shares=shares)[1:]
        return PathStep(lead, s_new, sd,
                        k_normal=planner.t.k_normal if planner.recovering else 0.0)
