"""Rigid-body dynamics of WallMo's arm: tau = M(q) qdd + V(q, qd) + g(q) + F(qd)  (eq. 5).

The paper gives Table 4 and says "constructed using the procedure in Craig
(2005)"; it leaves the geometry partly open.  The conventions used here:

* planar, gravity ``p.gravity`` = 9.81 m/s^2 along -y of the base frame;
* the prismatic axis is u = (cos q1, sin q1); the joint-3 origin is
  o3 = q2*u + a2*n with n = (sin q1, -cos q1)  (this reproduces eq. (3));
* link 1's centre of mass is at lc1 = h1/2 along u; link 2's at (q2 - h2/2) along u;
* link 3 with its glass has its centre of mass lc3 = 2*h3/3 from o3 along the
  panel's up axis w = (cos(q1+q3), sin(q1+q3)).  The paper's "2a3/3" names an
  undefined a3; we read it as 2*h3/3;
* out-of-plane inertias I_{1,33}, I_{2,11}, I_{3,33} as printed in Table 4;
  link 2 turns with q1, link 3 with q1 + q3;
* friction is viscous, F = k_f * qd.

Units: q in (rad, m, rad), qd in (rad/s, m/s, rad/s), tau in (N.m, N, N.m).

The statics of a start pose is here too: :func:`hold_problem` says whether the drives can
hold it against gravity.

All functions are closed-form scalar code on floats and tuples (3x3 numpy
calls cost more than the arithmetic at this size, and the FMUs run the
standard library only); :mod:`wallmo.robot.arrays` has M(q), V, g, F, the inverse
and forward dynamics and the energies as numpy arrays for host-side analysis.
"""
from __future__ import annotations

import math
from typing import Callable, NamedTuple, Sequence

from .params import DEFAULT, JOINT_EFFORT_UNITS, JOINT_NAMES, RobotParams


def mass_matrix_terms(q2: float, s3: float, c3: float, p: RobotParams = DEFAULT):
    """The six independent entries (M11, M12, M13, M22, M23, M33) of M(q).

    M depends on q2 [m] and q3 (through s3 = sin q3, c3 = cos q3) only.
    """
    return arm_model(p).mass(q2, s3, c3)


def bias_terms(q: Sequence[float], qd: Sequence[float], p: RobotParams = DEFAULT,
               friction: bool = True) -> tuple[float, float, float]:
    """V(q, qd) + g(q) (+ F(qd) if ``friction``): every torque but M qdd [N.m, N, N.m]."""
    q1, q2, q3 = q
    w1, v2, w3 = qd
    return arm_model(p).bias(q1, q2, q3, math.sin(q3), math.cos(q3), w1, v2, w3, friction)


class ArmModel(NamedTuple):
    """Scalar functions of one parameter set, its constants bound once (see :func:`arm_model`)."""

    mass: Callable      #: (q2, s3, c3) -> (M11, M12, M13, M22, M23, M33)
    bias: Callable      #: (q1, q2, q3, s3, c3, w1, v2, w3, friction=True) -> V + g (+ F)
    gravity: Callable   #: (q1, q2, q3) -> g(q)


#: arm_model's cache: id(params) -> (params, model); params are immutable, the reference keeps id unique.
_MODELS: dict[int, tuple[RobotParams, ArmModel]] = {}


def arm_model(p: RobotParams = DEFAULT) -> ArmModel:
    """The closed-form M(q), V + g + F and g(q) of ``p`` as scalar closures (cached per object).

    The one implementation of eq. 5: the public functions call it, and the
    plant's inner loop holds ``mass`` and ``bias``.  Constant products are
    formed once, in the order the expressions evaluate them, so the results
    are those of the plain formulas to the last bit.
    """
    hit = _MODELS.get(id(p))
    if hit is not None and hit[0] is p:
        return hit[1]
    if len(_MODELS) >= 64:
        _MODELS.clear()
    model = _build_model(p)
    _MODELS[id(p)] = (p, model)
    return model


def _build_model(p: RobotParams) -> ArmModel:
    sin, cos = math.sin, math.cos
    m2, m3, a2, l3, lc2 = p.m2, p.m3, p.a2, p.lc3, p.lc2
    # mass matrix constants
    m1lc1 = p.m1 * p.lc1 ** 2
    a2a2, l3l3, two_a2l3 = a2 * a2, l3 * l3, 2 * a2 * l3
    I1, I2, I3 = p.I1, p.I2, p.I3
    m3l3 = m3 * l3
    m22 = m2 + m3
    m33 = m3 * l3 * l3 + I3
    # Coriolis constants (partial derivatives of M)
    two_m2, two_m3 = 2 * m2, 2 * m3
    m2_3l3 = -2 * m3 * l3
    neg_m3l3 = -m3 * l3
    # gravity constants
    g = p.gravity
    gm3lc3 = g * m3 * l3
    gm23 = g * (m2 + m3)
    m1lc1_g = p.m1 * p.lc1
    kf1, kf2, kf3 = p.k_f

    def mass(q2, s3, c3):
        d2 = q2 - lc2
        m11 = (m1lc1 + m2 * d2 * d2
               + m3 * (q2 * q2 + a2a2 + l3l3 + 2 * q2 * l3 * c3 - two_a2l3 * s3)
               + I1 + I2 + I3)
        return (m11, m3 * (a2 - l3 * s3), m3l3 * (q2 * c3 - a2 * s3 + l3) + I3,
                m22, -m3 * l3 * s3, m33)

    def gravity(q1, q2, q3):
        s1, c1 = sin(q1), cos(q1)
        g3 = gm3lc3 * cos(q1 + q3)
        return (g * (m1lc1_g * c1 + m2 * (q2 - lc2) * c1 + m3 * (q2 * c1 + a2 * s1)) + g3,
                gm23 * s1, g3)

    def bias(q1, q2, q3, s3, c3, w1, v2, w3, friction=True):
        # Partial derivatives of M: dM/dq2 and dM/dq3 (M does not depend on q1).
        d11_2 = two_m2 * (q2 - lc2) + two_m3 * (q2 + l3 * c3)
        d13_2 = m3l3 * c3
        t = q2 * s3 + a2 * c3
        d11_3 = m2_3l3 * t
        d12_3 = neg_m3l3 * c3       # = d23_3
        d13_3 = neg_m3l3 * t
        # V = Mdot qd - 1/2 [qd^T dM/dq_i qd]_i
        md11 = d11_2 * v2 + d11_3 * w3
        md12 = d12_3 * w3
        md13 = d13_2 * v2 + d13_3 * w3
        v1 = md11 * w1 + md12 * v2 + md13 * w3
        vv2 = md12 * w1 + md12 * w3 - 0.5 * (d11_2 * w1 * w1 + 2 * d13_2 * w1 * w3)
        v3 = md13 * w1 + md12 * v2 - 0.5 * (d11_3 * w1 * w1 + 2 * d12_3 * w1 * v2
                                            + 2 * d13_3 * w1 * w3 + 2 * d12_3 * v2 * w3)
        g1, g2, g3 = gravity(q1, q2, q3)
        if friction:
            return v1 + g1 + kf1 * w1, vv2 + g2 + kf2 * v2, v3 + g3 + kf3 * w3
        return v1 + g1, vv2 + g2, v3 + g3

    return ArmModel(mass, bias, gravity)


def hold_problem(q: Sequence[float], p: RobotParams = DEFAULT) -> str | None:
    """Why the drives cannot hold joints q at rest against gravity with payload p.m3, or None.

    At rest a drive holds its joint with the gravity effort g_i(q); beyond its
    limit the arm falls from the start (the plant's drives saturate at t = 0).
    """
    g = arm_model(p).gravity(q[0], q[1], q[2])
    for i in range(3):
        if abs(g[i]) > p.tau_max[i]:
            return (f"start pose ({q[0]:.6g} rad, {q[1]:.6g} m, {q[2]:.6g} rad) cannot be held with a "
                    f"{p.m3:g} kg payload: the {JOINT_NAMES[i]} drive needs {abs(g[i]):.4g} "
                    f"{JOINT_EFFORT_UNITS[i]} against gravity, more than its limit of "
                    f"{p.tau_max[i]:g} {JOINT_EFFORT_UNITS[i]}")
    return None
