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

from ..limits import guard_path
from ..params import RobotParams
from ..pathspeed import RobustPathSpeed
from ..prediction import JACOBI_DELAY
from ..primitives import Pose, Primitive
from ..state import Field
from .base import Inputs, PathStep, Strategy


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

    def path_step(self, prim: Primitive, xe0: Pose, s: float, s_dot: float, s_dot_stick: float,
                  h: float, u: Inputs) -> PathStep:
        # The guard brakes within the efforts of the whole payload range, not of the interval the
        # controller has identified (u.payloads): braking that hard, its cap reverses the path
        # acceleration within a step and took the panel 0.55 mm off its path in a random
        # full-stick Slide (docs/mechanisms.md).
        q, p = u.q, self.p
        # The workspace guard caps the joystick's demand, which the planner then follows
        # within the drives' efforts (cutting the planner's own speed would step the efforts).
        sd_dem = guard_path(prim, s_prev=s, lead=0, s=s + s_dot_stick * h, s_dot=s_dot_stick, xe0=xe0,
                            h=h, q=q, p=p, s_dot_stick=s_dot_stick)[2]
        planner = self.planner
        sdd = planner.step(sd_dem, s_dot, u.tau, u.sat, h)
        sd = sd_dem if planner.free else s_dot + sdd * h
        # Never faster than the stick has asked for: the planner's jerk limit lands on a steady
        # stick's speed, but a stick released while the path still accelerates would be passed.
        self.top = max(self.top, abs(s_dot_stick))
        sd = min(max(sd, -self.top), self.top)
        lead = planner.lead
        # the demand is guarded already: this is the last resort, and lead stays the planner's
        s_new, sd = guard_path(prim, s_prev=s, lead=lead, s=s + sd * h, s_dot=sd, xe0=xe0, h=h, q=q,
                               p=p, s_dot_stick=0.0)[1:]
        return PathStep(lead, s_new, sd,
                        k_normal=planner.t.k_normal if planner.recovering else 0.0)
