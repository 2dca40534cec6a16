"""Dynamics tau = M qdd + V + g + F against an independent Lagrangian and energy conservation."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from wallmo.robot import arrays, dynamics
from wallmo.robot.params import DEFAULT, PAYLOAD_RANGE
from wallmo.operation.scenarios import LIFT_Q0

from .test_kinematics import random_joints


# --- an independent Lagrangian, written from the module's geometric conventions ---------
def com(q, p):
    q1, q2, q3 = q
    u = np.array([np.cos(q1), np.sin(q1)])
    n = np.array([np.sin(q1), -np.cos(q1)])
    w = np.array([np.cos(q1 + q3), np.sin(q1 + q3)])
    return [p.h1 / 2 * u, (q2 - p.h2 / 2) * u, q2 * u + p.a2 * n + 2 * p.h3 / 3 * w]


def kinetic(q, qd, p, eps=1e-20):
    """T from centre-of-mass velocities (complex-step derivative along qd) and link spins."""
    q, qd = np.asarray(q, float), np.asarray(qd, float)
    velocities = [np.imag(c) / eps for c in com(q + 1j * eps * qd, p)]
    masses = (p.m1, p.m2, p.m3)
    t = sum(0.5 * m * float(np.sum(v ** 2)) for m, v in zip(masses, velocities))
    # link 1 and 2 turn with q1 (inertias I_{1,33}, I_{2,11}); link 3 with q1 + q3 (I_{3,33})
    i1 = p.m1 * p.r1 ** 2 / 12
    i2 = p.m2 * (3 * p.r2 ** 2 + p.h2 ** 2) / 12
    i3 = p.m3 * (p.w3 ** 2 + p.h3 ** 2) / 12
    return t + 0.5 * (i1 + i2) * qd[0] ** 2 + 0.5 * i3 * (qd[0] + qd[2]) ** 2


def potential(q, p):
    return p.gravity * sum(m * c[1] for m, c in zip((p.m1, p.m2, p.m3), com(q, p)))


def lagrangian_bias(q, qd, p, h=1e-5):
    """V + g from Lagrange's equations with qdd = 0, by finite differences."""
    q, qd = np.asarray(q, float), np.asarray(qd, float)

    def momentum(qq):   # dT/dqd; T is quadratic in qd, so a unit central difference is exact
        return np.array([(kinetic(qq, qd + e, p) - kinetic(qq, qd - e, p)) / 2 for e in np.eye(3)])

    d_momentum_dt = (momentum(q + h * qd) - momentum(q - h * qd)) / (2 * h)
    dT_dq = np.array([(kinetic(q + h * e, qd, p) - kinetic(q - h * e, qd, p)) / (2 * h) for e in np.eye(3)])
    dP_dq = np.array([(potential(q + h * e, p) - potential(q - h * e, p)) / (2 * h) for e in np.eye(3)])
    return d_momentum_dt - dT_dq + dP_dq


@pytest.mark.parametrize("payload", [PAYLOAD_RANGE[0], 90.0, PAYLOAD_RANGE[1]])
def test_mass_matrix_symmetric_positive_definite(payload):
    p = DEFAULT.with_payload(payload)
    for q in random_joints(500, seed=10):
        m = arrays.mass_matrix(q, p)
        assert np.array_equal(m, m.T)
        assert np.min(np.linalg.eigvalsh(m)) > 0


def test_mass_matrix_equals_lagrangian_hessian():
    p = DEFAULT
    rng = np.random.default_rng(11)
    for q in random_joints(50, seed=11):
        qd = rng.normal(size=3)
        m = arrays.mass_matrix(q, p)
        assert math.isclose(0.5 * qd @ m @ qd, kinetic(q, qd, p), rel_tol=1e-9)


@pytest.mark.parametrize("payload", [40.0, 130.0])
def test_coriolis_and_gravity_equal_numerical_lagrangian(payload):
    p = DEFAULT.with_payload(payload).with_changes(k_f=(0.0, 0.0, 0.0))
    rng = np.random.default_rng(12)
    worst = 0.0
    for q in random_joints(40, seed=12):
        qd = rng.uniform(-2, 2, size=3)
        ours = np.array(dynamics.bias_terms(q, qd, p))
        ref = lagrangian_bias(q, qd, p)
        worst = max(worst, float(np.max(np.abs(ours - ref))))
    assert worst < 1e-6, worst


def test_friction_is_viscous():
    q, qd = (1.1, 0.8, 0.4708), (0.3, -0.2, 0.1)
    with_f = np.array(dynamics.bias_terms(q, qd, DEFAULT))
    without = np.array(dynamics.bias_terms(q, qd, DEFAULT, friction=False))
    assert np.allclose(with_f - without, np.array(DEFAULT.k_f) * qd, rtol=0, atol=1e-12)


def test_energy_conserved_without_friction_and_torque():
    p = DEFAULT.with_changes(k_f=(0.0, 0.0, 0.0))

    def rhs(_, x):
        return np.concatenate([x[3:], arrays.forward_dynamics(x[:3], x[3:], np.zeros(3), p)])

    x0 = np.array([0.9, 0.9, 0.6, 0.5, -0.3, 1.0])
    sol = solve_ivp(rhs, (0.0, 2.0), x0, method="DOP853", rtol=1e-12, atol=1e-12, dense_output=False,
                    t_eval=np.linspace(0, 2, 201))
    energy = [arrays.kinetic_energy(x[:3], x[3:], p) + arrays.potential_energy(x[:3], p)
              for x in sol.y.T]
    assert sol.success
    assert np.ptp(sol.y[0]) > 0.5       # the arm really moved (it falls)
    assert max(energy) - min(energy) < 1e-6


def test_inverse_and_forward_dynamics_agree():
    rng = np.random.default_rng(13)
    for q in random_joints(50, seed=13):
        qd, qdd = rng.normal(size=3), rng.normal(size=3)
        tau = arrays.inverse_dynamics(q, qd, qdd)
        assert np.allclose(arrays.forward_dynamics(q, qd, tau), qdd, rtol=1e-10, atol=1e-10)


def test_hold_problem_names_the_drive_and_the_payload():
    assert dynamics.hold_problem(LIFT_Q0, DEFAULT.with_payload(130.0)) is None
    msg = dynamics.hold_problem((0.0, 1.2, 1.5), DEFAULT.with_payload(130.0))
    assert msg.startswith("start pose (0 rad, 1.2 m, 1.5 rad) cannot be held with a 130 kg payload: "
                          "the q1 drive needs ") and "more than its limit of 1000 N.m" in msg
