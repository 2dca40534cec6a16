"""Motion primitives, and the general gamma_i against the paper's closed forms (with erratum)."""
import math

import numpy as np
import pytest

from wallmo.robot.kinematics import forward, joint3_origin
from wallmo.robot.params import DEFAULT
from wallmo.control.primitives import BY_MODE, LIFT, MOVE, SLIDE, can_lead, gamma, joint_rates, joints_on_path, lift_gamma_closed_form
from wallmo.operation.scenarios import LIFT_Q0

XE0 = forward(LIFT_Q0)


@pytest.mark.parametrize("prim", [MOVE, SLIDE, LIFT])
def test_tangent_is_the_derivative_of_the_path(prim):
    eps = 1e-6
    for s in np.linspace(-0.2, 0.2, 9):
        fd = (np.array(prim.pose(s + eps, XE0)) - np.array(prim.pose(s - eps, XE0))) / (2 * eps)
        assert np.allclose(prim.tangent(s, XE0), fd, atol=1e-8)
        assert prim.pose(0.0, XE0) == pytest.approx(XE0, abs=1e-15)


def test_slide_keeps_top_x_and_bottom_height():
    for s in np.linspace(-0.3, 0.3, 7):
        x, y, th = SLIDE.pose(s, XE0)
        # panel length 2 delta_y: bottom = top - 2 delta_y (-sin th, cos th)
        assert x == XE0[0]
        assert y - 2 * DEFAULT.delta_y * math.cos(th) == pytest.approx(
            XE0[1] - 2 * DEFAULT.delta_y * math.cos(XE0[2]), abs=1e-14)


@pytest.mark.parametrize("i", [0, 1, 2])
def test_general_lift_gamma_equals_closed_form(i):
    for s_true in np.linspace(-0.2, 0.35, 12):
        q = joints_on_path(LIFT, s_true, XE0)
        g = gamma(LIFT, i, q[i], XE0, s_guess=0.0)
        s_cf, d_cf = lift_gamma_closed_form(i, q[i], XE0)
        assert g is not None
        assert abs(g[0] - s_true) < 1e-9
        assert abs(g[0] - s_cf) < 1e-9
        assert abs(g[1] - d_cf) < 1e-9 * max(1.0, abs(d_cf))


def test_printed_dgamma3_has_the_wrong_sign_on_its_first_term():
    """Erratum: the paper prints +sin(.)(x~0 sin(.) - a2)/cos(.)^2 - x~0 for d gamma_Lift,3 / d q3."""
    xt0, _ = joint3_origin(*XE0)
    a2 = DEFAULT.a2
    q = joints_on_path(LIFT, 0.1, XE0)
    ang = math.pi / 2 + XE0[2] - q[2]
    printed = math.sin(ang) * (xt0 * math.sin(ang) - a2) / math.cos(ang) ** 2 - xt0
    corrected = -math.sin(ang) * (xt0 * math.sin(ang) - a2) / math.cos(ang) ** 2 - xt0
    general = gamma(LIFT, 2, q[2], XE0, 0.0)[1]
    eps = 1e-6
    fd = (lift_gamma_closed_form(2, q[2] + eps, XE0)[0] - lift_gamma_closed_form(2, q[2] - eps, XE0)[0]) / (2 * eps)
    assert general == pytest.approx(corrected, rel=1e-9)
    assert general == pytest.approx(fd, rel=1e-7)
    assert abs(printed - corrected) > 0.1 * abs(corrected)


@pytest.mark.parametrize("prim", [MOVE, SLIDE, LIFT])
def test_gamma_inverts_the_joint_path_for_every_leading_joint(prim):
    for s_true in np.linspace(-0.1, 0.1, 5):
        q = joints_on_path(prim, s_true, XE0)
        for i in range(3):
            if not can_lead(prim, i, q, s_true, XE0):
                continue
            s, d = gamma(prim, i, q[i], XE0, s_guess=s_true + 0.01)
            assert s == pytest.approx(s_true, abs=1e-10)
            assert d == pytest.approx(1.0 / joint_rates(prim, q, s_true, XE0)[i], rel=1e-9)


def test_a_joint_that_does_not_move_along_the_path_cannot_lead():
    """On Move with q1 = 0 the prismatic axis is horizontal: q2 alone moves the panel, and
    q1 and q3 do not move along the path (dq1/ds = dq3/ds = 0), so they cannot lead."""
    q = (0.0, 0.9, math.pi / 2 - 0.2)
    xe0 = forward(q)
    rates = joint_rates(MOVE, q, 0.0, xe0)
    assert abs(rates[0]) < 1e-12 and abs(rates[2]) < 1e-12 and rates[1] == pytest.approx(1.0)
    assert not can_lead(MOVE, 0, q, 0.0, xe0) and not can_lead(MOVE, 2, q, 0.0, xe0)
    assert can_lead(MOVE, 1, q, 0.0, xe0)
    assert gamma(MOVE, 0, q[0], xe0, 0.0) is None
    assert gamma(MOVE, 1, q[1] + 0.01, xe0, 0.0)[0] == pytest.approx(0.01, abs=1e-12)


def test_modes_map_to_primitives():
    assert BY_MODE == {1: MOVE, 2: SLIDE, 3: LIFT}
