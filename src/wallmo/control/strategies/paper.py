"""The paper's strategy (eqs. 6-10): the slowest saturated joint along the path leads.

While a joint leads, s is re-derived from its measured position, s = gamma_i*(q_i*), and
s_dot = d gamma/dq * qd_i* (eqs. 8, 10 with t* = t); the leader is commanded the joystick's
speed (``lead_s_dot``), which it cannot reach.  Our readings where the paper is silent
(alpha < 0, eq. 8 when the joystick is the slower, speed-controlled drives) are in
docs/core.md ("Strategies").
"""
from __future__ import annotations

from ..primitives import Pose, Primitive, gamma
from .base import Inputs
from .nominal import Nominal


class Paper(Nominal):
    """Eqs. 6-10: the nominal path, re-derived from the leading saturated joint while one leads."""

    name = "paper"
    # Measured (docs/results.md, "Varying communication step"): the drives spread a reference's
    # change over the next step, so a short step after a long one saturates joints that follow
    # the path; eq. 6 hands them the lead, each new leader is commanded the stick's speed, and
    # the lead chatters until the path runs backwards.
    fixed_step_only = ("under a varying step its lead chatters between the joints and the panel "
                       "can go the wrong way (docs/results.md, \"Varying communication step\")")

    def propose(self, prim: Primitive, xe0: Pose, s: float, s_dot_stick: float, h: float,
                u: Inputs) -> tuple[int, float, float]:
        best = super().propose(prim, xe0, s, s_dot_stick, h, u)
        if s_dot_stick == 0.0:
            return best
        direction = 1.0 if s_dot_stick > 0 else -1.0
        for i in range(3):
            if not u.sat[i]:
                continue
            g = gamma(prim, i, u.q[i], xe0, s, self.p)
            if g is None:
                continue
            s_i, dgamma = g
            sd_i = dgamma * u.qd[i]
            if direction * sd_i < direction * best[2]:
                best = (i + 1, s_i, sd_i)
        return best
