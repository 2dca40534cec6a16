"""The arm's kinematics and dynamics as numpy arrays, and the plant's RK4 stability limit.

Host-side analysis only (tests, benchmarks, the saturation study): these wrap
the scalar code of :mod:`wallmo.robot.kinematics`, :mod:`wallmo.robot.dynamics` and
:mod:`wallmo.robot.plant`, which is what the FMUs run.  This module is never
bundled in an FMU, whose Python code uses the standard library only.

Units: q in (rad, m, rad), qd in (rad/s, m/s, rad/s), tau in (N.m, N, N.m).
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from .dynamics import arm_model, bias_terms, mass_matrix_terms
from .kinematics import jacobian_rows
from .params import DEFAULT, RobotParams
from .plant import Plant


def jacobian(q: Sequence[float], p: RobotParams = DEFAULT) -> np.ndarray:
    """Analytic Jacobian d(x, y, theta)/dq (3x3, mixed units); det J = -q2."""
    return np.array(jacobian_rows(q, p))


def jacobian_dot(q: Sequence[float], qd: Sequence[float], p: RobotParams = DEFAULT) -> np.ndarray:
    """Time derivative dJ/dt of the Jacobian for joint speeds qd (3x3)."""
    q1, q2, q3 = q
    w1, v2, w3 = qd
    s1, c1 = math.sin(q1), math.cos(q1)
    s13, c13 = math.sin(q1 + q3), math.cos(q1 + q3)
    w13 = w1 + w3
    a_dot = (-p.delta_y * c13 - p.delta_x * s13) * w13
    b_dot = (p.delta_x * c13 - p.delta_y * s13) * w13
    return np.array([
        [-p.a2 * s1 * w1 - c1 * w1 * q2 - s1 * v2 + a_dot, -s1 * w1, a_dot],
        [p.a2 * c1 * w1 - s1 * w1 * q2 + c1 * v2 + b_dot, c1 * w1, b_dot],
        [0.0, 0.0, 0.0]])


def mass_matrix(q: Sequence[float], p: RobotParams = DEFAULT) -> np.ndarray:
    """Joint-space mass matrix M(q) (3x3, symmetric positive definite)."""
    m11, m12, m13, m22, m23, m33 = mass_matrix_terms(q[1], math.sin(q[2]), math.cos(q[2]), p)
    return np.array([[m11, m12, m13], [m12, m22, m23], [m13, m23, m33]])


def coriolis(q: Sequence[float], qd: Sequence[float], p: RobotParams = DEFAULT) -> np.ndarray:
    """Centrifugal and Coriolis torques V(q, qd) [N.m, N, N.m]."""
    return np.array(bias_terms(q, qd, p, friction=False)) - gravity(q, p)


def gravity(q: Sequence[float], p: RobotParams = DEFAULT) -> np.ndarray:
    """Gravity torques g(q) [N.m, N, N.m]."""
    return np.array(arm_model(p).gravity(q[0], q[1], q[2]))


def friction(qd: Sequence[float], p: RobotParams = DEFAULT) -> np.ndarray:
    """Viscous friction F(qd) = k_f * qd [N.m, N, N.m]."""
    return np.array([p.k_f[i] * qd[i] for i in range(3)])


def inverse_dynamics(q, qd, qdd, p: RobotParams = DEFAULT) -> np.ndarray:
    """Joint torques tau = M qdd + V + g + F that produce accelerations qdd."""
    return mass_matrix(q, p) @ np.asarray(qdd, float) + np.array(bias_terms(q, qd, p))


def forward_dynamics(q, qd, tau, p: RobotParams = DEFAULT) -> np.ndarray:
    """Accelerations qdd [rad/s^2, m/s^2, rad/s^2] under joint torques tau."""
    return np.linalg.solve(mass_matrix(q, p), np.asarray(tau, float) - np.array(bias_terms(q, qd, p)))


def com_positions(q: Sequence[float], p: RobotParams = DEFAULT) -> np.ndarray:
    """Centres of mass of links 1, 2, 3 in the base frame (3x2) [m]."""
    q1, q2, q3 = q
    u = np.array([math.cos(q1), math.sin(q1)])
    n = np.array([math.sin(q1), -math.cos(q1)])
    w = np.array([math.cos(q1 + q3), math.sin(q1 + q3)])
    o3 = q2 * u + p.a2 * n
    return np.array([p.lc1 * u, (q2 - p.lc2) * u, o3 + p.lc3 * w])


def kinetic_energy(q, qd, p: RobotParams = DEFAULT) -> float:
    """Kinetic energy 1/2 qd^T M qd [J]."""
    qd = np.asarray(qd, float)
    return 0.5 * float(qd @ mass_matrix(q, p) @ qd)


def potential_energy(q, p: RobotParams = DEFAULT) -> float:
    """Gravitational potential energy [J], zero at y = 0 of the base frame."""
    y = com_positions(q, p)[:, 1]
    return p.gravity * float(p.m1 * y[0] + p.m2 * y[1] + p.m3 * y[2])


def rk4_stability_limit(plant: Plant) -> float:
    """Largest RK4 step [s] that is stable for the arm + drives linearised at its state.

    Linearises the state derivative numerically (central differences) and
    bisects for the largest h with |R(lambda h)| <= 1 for every eigenvalue,
    R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24.  A drive at its limit makes a
    mode unstable in continuous time (the arm falls); the result is then 0.
    """
    x0 = list(plant._x)
    eps = 1e-7
    a = np.zeros((9, 9))
    for j in range(9):
        xp, xm = list(x0), list(x0)
        xp[j] += eps
        xm[j] -= eps
        a[:, j] = (np.array(plant._deriv(xp)[0]) - np.array(plant._deriv(xm)[0])) / (2 * eps)
    lam = np.linalg.eigvals(a)

    def stable(h: float) -> bool:
        z = lam * h
        return bool(np.all(np.abs(1 + z + z ** 2 / 2 + z ** 3 / 6 + z ** 4 / 24) <= 1 + 1e-12))

    lo, hi = 0.0, 0.1
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return lo
