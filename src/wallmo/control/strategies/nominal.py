"""The nominal strategy (paper Fig. 6): the path speed is the joystick's, whatever the drives can do."""
from __future__ import annotations

from ..limits import guard_path
from ..primitives import Pose, Primitive
from .base import Inputs, PathStep, Strategy


class Nominal(Strategy):
    """s_dot = alpha * knob * s_max; s integrates it, within the safe workspace."""

    name = "nominal"

    def path_step(self, prim: Primitive, xe0: Pose, s: float, s_dot: float, s_dot_stick: float,
                  h: float, u: Inputs) -> PathStep:
        lead, s_new, sd = self.propose(prim, xe0, s, s_dot_stick, h, u)
        # the workspace guard brakes s and stops it at the boundary; a limited step is led by it
        lead, s_new, sd = guard_path(prim=prim, s_prev=s, lead=lead, s=s_new, s_dot=sd, xe0=xe0,
                                     h=h, q=u.q, p=self.p, s_dot_stick=s_dot_stick)
        return PathStep(lead, s_new, sd, lead_s_dot=s_dot_stick)

    def propose(self, prim: Primitive, xe0: Pose, s: float, s_dot_stick: float, h: float,
                u: Inputs) -> tuple[int, float, float]:
        """(lead, s, s_dot) before the workspace guard: the joystick leads."""
        return 0, s + s_dot_stick * h, s_dot_stick
