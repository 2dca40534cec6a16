"""Planar kinematics of WallMo's arm (paper Section 3.1, eqs. 1-4).

Joint coordinates q = (q1 [rad], q2 [m], q3 [rad]); tool pose
x_e = (x [m], y [m], theta [rad]) of the tool frame at the top of the glass
panel, in the base frame.  theta = 0 is a vertical panel.
"""
from __future__ import annotations

import math
from typing import Sequence

from .params import DEFAULT, JOINT_NAMES, JOINT_UNITS, RobotParams

HALF_PI = math.pi / 2


def forward(q: Sequence[float], p: RobotParams = DEFAULT) -> tuple[float, float, float]:
    """Tool pose (x [m], y [m], theta [rad]) of joints q, exactly as printed after eq. (3)."""
    q1, q2, q3 = q
    s1, c1 = math.sin(q1), math.cos(q1)
    s13, c13 = math.sin(q1 + q3), math.cos(q1 + q3)
    x = p.a2 * s1 + p.delta_y * c13 + p.delta_x * s13 + c1 * q2
    y = -p.a2 * c1 - p.delta_x * c13 + p.delta_y * s13 + s1 * q2
    return (x, y, q1 + q3 - HALF_PI)


def joint3_origin(x: float, y: float, theta: float, p: RobotParams = DEFAULT) -> tuple[float, float]:
    """(x~, y~) of eq. (4) [m]: the joint-3 origin for tool pose (x, y, theta)."""
    c, s = math.cos(HALF_PI + theta), math.sin(HALF_PI + theta)
    return (x - p.delta_y * c - p.delta_x * s, y - p.delta_y * s + p.delta_x * c)


def check_joint_limits(q: Sequence[float], p: RobotParams = DEFAULT, tol: float = 1e-12) -> None:
    """Raise ValueError naming the joint and value if q is outside Table 3's range."""
    if len(q) != 3:
        raise ValueError(f"expected 3 joint values (q1 rad, q2 m, q3 rad), got {len(q)}: {tuple(q)!r}")
    for i, (qi, lo, hi) in enumerate(zip(q, p.q_min, p.q_max)):
        if not math.isfinite(qi):
            raise ValueError(f"{JOINT_NAMES[i]} = {qi!r} {JOINT_UNITS[i]} is not a finite number")
        if qi < lo - tol or qi > hi + tol:
            raise ValueError(
                f"{JOINT_NAMES[i]} = {qi:.6g} {JOINT_UNITS[i]} is outside the joint range "
                f"[{lo:.6g}, {hi:.6g}] {JOINT_UNITS[i]} (Table 3)")


def inverse(pose: Sequence[float], p: RobotParams = DEFAULT, check_limits: bool = True
            ) -> tuple[float, float, float]:
    """Joints (q1 [rad], q2 [m], q3 [rad]) for tool pose (x, y, theta), eq. (4).

    Raises ValueError naming the value when the pose is unreachable
    (x~^2 + y~^2 < a2^2) or, with ``check_limits``, outside Table 3's ranges.
    """
    x, y, theta = pose
    xt, yt = joint3_origin(x, y, theta, p)
    r2 = xt * xt + yt * yt - p.a2 * p.a2
    if not (r2 > 0.0):
        raise ValueError(
            f"pose (x={x:.6g} m, y={y:.6g} m, theta={theta:.6g} rad) is unreachable: "
            f"joint-3 origin at distance {math.sqrt(max(xt * xt + yt * yt, 0.0)):.6g} m "
            f"is within a2 = {p.a2} m of the base")
    q2 = math.sqrt(r2)
    arg = (q2 * yt + p.a2 * xt) / (q2 * q2 + p.a2 * p.a2)
    q1 = math.asin(max(-1.0, min(1.0, arg)))
    # asin has range [-pi/2, pi/2]; Table 3's q1 range lies inside it, so the
    # branch is unique there.  Check the other branch would not fit better.
    q3 = HALF_PI + theta - q1
    q = (q1, q2, q3)
    if check_limits:
        check_joint_limits(q, p, tol=1e-9)
    return q


def jacobian_rows(q: Sequence[float], p: RobotParams = DEFAULT):
    """Analytic Jacobian d(x, y, theta)/dq as 3 rows of 3 floats (mixed units); det J = -q2.

    :func:`wallmo.robot.arrays.jacobian` is the same as a numpy array.
    """
    q1, q2, q3 = q
    s1, c1 = math.sin(q1), math.cos(q1)
    s13, c13 = math.sin(q1 + q3), math.cos(q1 + q3)
    a = -p.delta_y * s13 + p.delta_x * c13   # d x / d q3
    b = p.delta_x * s13 + p.delta_y * c13    # d y / d q3
    return ((p.a2 * c1 - s1 * q2 + a, c1, a),
            (p.a2 * s1 + c1 * q2 + b, s1, b),
            (1.0, 0.0, 1.0))


def solve_jacobian(q: Sequence[float], v: Sequence[float], p: RobotParams = DEFAULT
                   ) -> tuple[float, float, float]:
    """Joint speeds J(q)^-1 v for a tool twist v = (xd [m/s], yd [m/s], thetad [rad/s]).

    Closed form: subtracting column 3 from column 1 leaves a 2x2 block with
    determinant -q2, so this is exact and cheap.  Raises ValueError at q2 = 0.
    """
    q1, q2, q3 = q
    if q2 == 0.0:
        raise ValueError("Jacobian is singular at q2 = 0 m")
    vx, vy, vt = v
    s1, c1 = math.sin(q1), math.cos(q1)
    s13, c13 = math.sin(q1 + q3), math.cos(q1 + q3)
    a = -p.delta_y * s13 + p.delta_x * c13
    b = p.delta_x * s13 + p.delta_y * c13
    # With w = q1d, q3d = vt - w:  [a2 c1 - s1 q2, c1; a2 s1 + c1 q2, s1] [w; q2d] = [vx - a vt; vy - b vt]
    rx, ry = vx - a * vt, vy - b * vt
    m11, m12 = p.a2 * c1 - s1 * q2, c1
    m21, m22 = p.a2 * s1 + c1 * q2, s1
    det = m11 * m22 - m12 * m21   # = -q2
    w = (rx * m22 - m12 * ry) / det
    v2 = (m11 * ry - m21 * rx) / det
    return (w, v2, vt - w)
