"""The robust strategy: the path speed follows the joystick within every drive's effort limit.

Its rate of change is bounded so that no drive is asked for more effort than
it has; the bounds come from the path dynamics identified online from the
measured efforts (:mod:`wallmo.pathspeed`).  s integrates the resulting
s_dot, so no position is slaved to a measurement.  While a drive has
saturated anyway the pose error across the path is corrected with a higher
gain.  A mode change waits until the path has come to rest, so a primitive
never ends while the panel still moves along it.
"""
from __future__ import annotations

from ..limits import guard_path, path_effort_terms
from ..params import RobotParams
from ..pathspeed import RobustPathSpeed
from ..prediction import JACOBI_DELAY
from ..primitives import Pose, Primitive
from ..state import Field
from .base import Inputs, PathStep, Strategy

#: Time [s] the demand guard leaves the planner to build up its brake from zero to the guard's
#: budget (measured: 0.01 s left a random Slide 0.47 mm off its path, 0.04 s cost 2 % of the Lift).
DEMAND_RISE = 0.02


class Robust(Strategy):
    """The joystick's path speed, its acceleration planned by :class:`RobustPathSpeed`."""

    name = "robust"
    rests_before_mode_change = True
    #: the planner, and the largest path speed the stick has asked for in this primitive
    STATE = (Field("planner", RobustPathSpeed), Field("top"))

    def __init__(self, params: RobotParams, delay: int = JACOBI_DELAY):
        super().__init__(params, delay)
        self.planner = RobustPathSpeed(params.tau_max, delay=delay)

    def reset(self) -> None:
        self.planner.reset()
        self.top = 0.0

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

    def path_step(self, prim: Primitive, xe0: Pose, s: float, s_dot: float, s_dot_stick: float,
                  h: float, u: Inputs) -> PathStep:
        q, p = u.q, self.p
        # The workspace guard caps the joystick's demand, which the planner then follows
        # within the drives' efforts (cutting the planner's own speed would step the efforts).
        # It brakes within the payload interval the controller has identified, and leaves the
        # planner DEMAND_RISE to build up that brake: the planner's jerk limit cannot turn the
        # path's acceleration round within a step, and the last resort below would then clip
        # the path at the full budget, which the drives do not follow.
        sd_dem = guard_path(prim, s_prev=s, lead=0, s=s + s_dot_stick * h, s_dot=s_dot_stick, xe0=xe0,
                            h=h, q=q, p=p, s_dot_stick=s_dot_stick, payloads=u.payloads,
                            rise=DEMAND_RISE)[2]
        planner = self.planner
        sdd = planner.step(sd_dem, s_dot, u.tau, u.sat, h, self._efforts(prim, xe0, s, s_dot, u))
        sd = sd_dem if planner.free else s_dot + sdd * h
        # Never faster than the stick has asked for: the planner's jerk limit lands on a steady
        # stick's speed, but a stick released while the path still accelerates would be passed.
        self.top = max(self.top, abs(s_dot_stick))
        sd = min(max(sd, -self.top), self.top)
        lead = planner.lead
        # the demand is guarded already: this is the last resort, and lead stays the planner's
        s_new, sd = guard_path(prim, s_prev=s, lead=lead, s=s + sd * h, s_dot=sd, xe0=xe0, h=h, q=q,
                               p=p, s_dot_stick=0.0, payloads=u.payloads)[1:]
        return PathStep(lead, s_new, sd,
                        k_normal=planner.t.k_normal if planner.recovering else 0.0)
