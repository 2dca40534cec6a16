"""Motion primitives Move, Slide and Lift (paper Section 4) and their joint maps gamma_i.

A primitive is a path beta(s, x_e0) of the tool pose x_e = (x [m], y [m],
theta [rad]) in a path parameter s, starting at the latched pose x_e0:

    Move:  (x0 + s, y0, theta0)                                  s in m
    Slide: (x0, y0 + 2 delta_y (cos(theta0 + s) - cos theta0), theta0 + s)   s in rad
    Lift:  (x0, y0 + s, theta0)                                  s in m

Section 5.2 needs, for each joint i, the map gamma_i: q_i -> s that inverts
s -> IK(beta(s, x_e0))_i.  :func:`gamma` computes it generally by a
one-dimensional Newton root find (warm-started from a guess), with

    d gamma_i / d q_i = 1 / (J(q)^-1 d beta / d s)_i.

A joint whose speed along the path, (J^-1 d beta/ds)_i, is (near) zero does
not move along the path there and cannot lead: gamma_i is not invertible.

Erratum in the paper (Section 6): the printed d gamma_Lift,3 / d q3 has the
wrong sign on its first term.  Since gamma_Lift,3(q3) = gamma_Lift,1(pi/2 +
theta0 - q3), the correct derivative is -d gamma_Lift,1/d q1 evaluated at
q1 = pi/2 + theta0 - q3; see :func:`lift_gamma_closed_form`.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Sequence

from ..robot.kinematics import HALF_PI, inverse, joint3_origin, solve_jacobian
from ..robot.params import DEFAULT, RobotParams

Pose = tuple[float, float, float]



class Mode(enum.IntEnum):
    """Joystick mode: the primitive the stick drives; HOLD keeps the pose."""

    HOLD = 0
    MOVE = 1
    SLIDE = 2
    LIFT = 3

    @property
    def label(self) -> str:
        """The name the FMUs' descriptions and the results use: "hold", "move", "slide", "lift"."""
        return self.name.lower()


#: Default path speeds (Move [m/s], Slide [rad/s], Lift [m/s]) of an operator
#: at which no drive saturates: these are the install scenario's and the
#: controller's (and its FMU's) defaults.
OPERATOR_S_MAX = (0.1, 0.1, 0.05)
#: Below this |dq_i/ds| a joint is taken not to move along the path (cannot lead).
LEAD_RATE_MIN = 1e-6


@dataclass(frozen=True)
class Primitive:
    """A tool path beta(s, x_e0).  Subclasses give the pose and its s-derivative."""

    name: str
    mode: int
    s_unit: str

    def pose(self, s: float, xe0: Pose, p: RobotParams = DEFAULT) -> Pose:
        raise NotImplementedError

    def tangent(self, s: float, xe0: Pose, p: RobotParams = DEFAULT) -> Pose:
        """d beta / d s at s [m/unit s, m/unit s, rad/unit s]."""
        raise NotImplementedError

    def progress(self, pose: Pose, xe0: Pose, p: RobotParams = DEFAULT) -> float:
        """The path parameter s [unit s] of the point of the path nearest to ``pose`` (the pose
        projected onto the path that starts at ``xe0``)."""
        raise NotImplementedError

    def deviation(self, pose: Pose, xe0: Pose, p: RobotParams = DEFAULT) -> tuple[float, float]:
        """(position [m], angle [rad]) distance of ``pose`` from the path that starts at ``xe0``:
        what the path keeps and the pose does not."""
        raise NotImplementedError


class Move(Primitive):
    def pose(self, s, xe0, p=DEFAULT):
        return (xe0[0] + s, xe0[1], xe0[2])

    def tangent(self, s, xe0, p=DEFAULT):
        return (1.0, 0.0, 0.0)

    def progress(self, pose, xe0, p=DEFAULT):
        return pose[0] - xe0[0]

    def deviation(self, pose, xe0, p=DEFAULT):
        """Move keeps y and theta."""
        return abs(pose[1] - xe0[1]), abs(pose[2] - xe0[2])


class Slide(Primitive):
    def pose(self, s, xe0, p=DEFAULT):
        th = xe0[2] + s
        return (xe0[0], xe0[1] + 2 * p.delta_y * (math.cos(th) - math.cos(xe0[2])), th)

    def tangent(self, s, xe0, p=DEFAULT):
        return (0.0, -2 * p.delta_y * math.sin(xe0[2] + s), 1.0)

    def progress(self, pose, xe0, p=DEFAULT):
        return pose[2] - xe0[2]

    def deviation(self, pose, xe0, p=DEFAULT):
        """Slide keeps x and y - 2 delta_y cos theta (its arc); theta is its parameter, so no
        angle is off the path."""
        arc = (pose[1] - 2 * p.delta_y * math.cos(pose[2])) - (xe0[1] - 2 * p.delta_y * math.cos(xe0[2]))
        return math.hypot(pose[0] - xe0[0], arc), 0.0


class Lift(Primitive):
    def pose(self, s, xe0, p=DEFAULT):
        return (xe0[0], xe0[1] + s, xe0[2])

    def tangent(self, s, xe0, p=DEFAULT):
        return (0.0, 1.0, 0.0)

    def progress(self, pose, xe0, p=DEFAULT):
        return pose[1] - xe0[1]

    def deviation(self, pose, xe0, p=DEFAULT):
        """Lift keeps x and theta."""
        return abs(pose[0] - xe0[0]), abs(pose[2] - xe0[2])


MOVE = Move(Mode.MOVE.label, Mode.MOVE, "m")
SLIDE = Slide(Mode.SLIDE.label, Mode.SLIDE, "rad")
LIFT = Lift(Mode.LIFT.label, Mode.LIFT, "m")
#: Primitives by joystick mode (HOLD has none).
BY_MODE: dict[int, Primitive] = {p.mode: p for p in (MOVE, SLIDE, LIFT)}


def joints_on_path(prim: Primitive, s: float, xe0: Pose, p: RobotParams = DEFAULT) -> tuple:
    """Joints IK(beta(s, x_e0)) at path parameter s (limits not checked)."""
    return inverse(prim.pose(s, xe0, p), p, check_limits=False)


def joint_rates(prim: Primitive, q: Sequence[float], s: float, xe0: Pose,
                p: RobotParams = DEFAULT) -> tuple:
    """dq/ds = J(q)^-1 d beta/ds at joints q on the path."""
    return solve_jacobian(q, prim.tangent(s, xe0, p), p)


def gamma(prim: Primitive, i: int, qi: float, xe0: Pose, s_guess: float = 0.0,
          p: RobotParams = DEFAULT, tol: float = 1e-13, max_iter: int = 30) -> tuple[float, float] | None:
    """Path parameter s at which joint i (0-based) has coordinate qi, and d gamma_i/d q_i.

    Newton's method on IK(beta(s))_i - qi from ``s_guess`` (warm start).
    Returns None when joint i cannot lead there (it does not move along the
    path, or no s on the path gives qi).
    """
    s = s_guess
    for _ in range(max_iter):
        try:
            q = joints_on_path(prim, s, xe0, p)
        except ValueError:
            return None
        rate = joint_rates(prim, q, s, xe0, p)[i]
        if abs(rate) < LEAD_RATE_MIN:
            return None
        ds = (qi - q[i]) / rate
        # Limit each step to a physically sensible change of s (robustness far from the root).
        if ds > 0.5:
            ds = 0.5
        elif ds < -0.5:
            ds = -0.5
        s += ds
        if abs(ds) <= tol * (1.0 + abs(s)):
            q = joints_on_path(prim, s, xe0, p)
            return s, 1.0 / joint_rates(prim, q, s, xe0, p)[i]
    return None


def can_lead(prim: Primitive, i: int, q: Sequence[float], s: float, xe0: Pose,
             p: RobotParams = DEFAULT) -> bool:
    """Whether joint i (0-based) moves along the path at joints q (and so can lead)."""
    return abs(joint_rates(prim, q, s, xe0, p)[i]) >= LEAD_RATE_MIN


def lift_gamma_closed_form(i: int, qi: float, xe0: Pose, p: RobotParams = DEFAULT,
                           sign: float = 1.0) -> tuple[float, float]:
    """Section 6's closed-form gamma_Lift,i(q_i) and its derivative, erratum corrected.

    i is 0-based (0: q1, 1: q2, 2: q3).  For q2 the root sign is ``sign`` (the
    paper restricts to y~ > 0, i.e. +1).  Returns (s, d s / d q_i).
    """
    xt0, yt0 = joint3_origin(*xe0, p)
    a2 = p.a2
    if i == 1:
        root = math.sqrt(qi * qi + a2 * a2 - xt0 * xt0)
        return sign * root - yt0, sign * qi / root
    q1 = qi if i == 0 else HALF_PI + xe0[2] - qi
    s1, c1 = math.sin(q1), math.cos(q1)
    s = (s1 * xt0 - a2) / c1 - yt0
    d1 = s1 * (xt0 * s1 - a2) / c1 ** 2 + xt0
    return s, (d1 if i == 0 else -d1)
