"""Kinematics: FK as printed after eq. (3), IK eq. (4), Jacobian and its derivative."""
import math

import numpy as np
import pytest

from wallmo.robot.arrays import jacobian, jacobian_dot
from wallmo.robot.kinematics import check_joint_limits, forward, inverse, solve_jacobian
from wallmo.robot.params import DEFAULT


def random_joints(n, seed=0, p=DEFAULT):
    rng = np.random.default_rng(seed)
    return rng.uniform(p.q_min, p.q_max, size=(n, 3))


def test_fk_ik_identity():
    worst = 0.0
    for q in random_joints(2000):
        q_back = inverse(forward(q))
        worst = max(worst, float(np.max(np.abs(np.array(q_back) - q))))
    assert worst < 1e-12


def test_forward_is_the_chain_of_eq2_and_matches_eq3():
    """0T_e as a chain (o3 = q2 u + a2 n, panel frame at q1 + q3 - pi/2, then 3T_e of eq. 1)
    equals the matrix printed in eq. (3), and K(q) is its translation and angle."""
    p = DEFAULT

    def rot(t):
        return np.array([[math.cos(t), -math.sin(t), 0], [math.sin(t), math.cos(t), 0], [0, 0, 1]])

    def trans(x, y):
        return np.array([[1, 0, x], [0, 1, y], [0, 0, 1]])

    for q1, q2, q3 in random_joints(50, seed=1):
        s1, c1, s13, c13 = math.sin(q1), math.cos(q1), math.sin(q1 + q3), math.cos(q1 + q3)
        eq3 = np.array([
            [s13, c13, p.a2 * s1 + p.delta_y * c13 + p.delta_x * s13 + c1 * q2],
            [-c13, s13, -p.a2 * c1 - p.delta_x * c13 + p.delta_y * s13 + s1 * q2],
            [0, 0, 1]])
        chain = (trans(q2 * c1 + p.a2 * s1, q2 * s1 - p.a2 * c1) @ rot(q1 + q3 - math.pi / 2)
                 @ trans(p.delta_x, p.delta_y))
        assert np.allclose(chain, eq3, atol=1e-14)
        x, y, th = forward((q1, q2, q3))
        assert np.allclose([x, y], eq3[:2, 2], atol=1e-15)
        assert th == pytest.approx(q1 + q3 - math.pi / 2)
        assert math.atan2(eq3[1, 0], eq3[0, 0]) == pytest.approx(th, abs=1e-14)


def test_jacobian_matches_finite_differences():
    eps = 1e-6
    for q in random_joints(200, seed=2):
        j = jacobian(q)
        fd = np.zeros((3, 3))
        for k in range(3):
            dq = np.zeros(3)
            dq[k] = eps
            fd[:, k] = (np.array(forward(q + dq)) - np.array(forward(q - dq))) / (2 * eps)
        assert np.max(np.abs(j - fd)) < 1e-7


def test_jacobian_determinant_is_minus_q2():
    for q in random_joints(200, seed=3):
        assert math.isclose(np.linalg.det(jacobian(q)), -q[1], rel_tol=1e-12)


def test_jacobian_dot_matches_finite_differences():
    rng = np.random.default_rng(4)
    eps = 1e-6
    for q in random_joints(100, seed=4):
        qd = rng.normal(size=3)
        fd = (jacobian(q + eps * qd) - jacobian(q - eps * qd)) / (2 * eps)
        assert np.max(np.abs(jacobian_dot(q, qd) - fd)) < 1e-7


def test_solve_jacobian_matches_linear_solve():
    rng = np.random.default_rng(5)
    for q in random_joints(200, seed=5):
        v = rng.normal(size=3)
        assert np.allclose(solve_jacobian(q, v), np.linalg.solve(jacobian(q), v), rtol=1e-11, atol=1e-12)


def test_unreachable_pose_names_the_value():
    with pytest.raises(ValueError, match="unreachable"):
        inverse((DEFAULT.delta_x, DEFAULT.delta_y, 0.0))  # joint 3 at the base


@pytest.mark.parametrize("joint, value", [(0, 1.5), (1, 0.5), (2, -0.2)])
def test_pose_outside_joint_limits_names_joint_and_value(joint, value):
    q = [1.1, 0.8, 0.4708]
    q[joint] = value
    pose = forward(q)
    with pytest.raises(ValueError, match=rf"q{joint + 1} = {value:g}.*outside the joint range"):
        inverse(pose)
    with pytest.raises(ValueError, match=rf"q{joint + 1}"):
        check_joint_limits(q)


def test_nan_joint_is_rejected():
    with pytest.raises(ValueError, match="q2 = nan"):
        check_joint_limits((1.0, float("nan"), 0.3))
