"""Time-optimal Lift (wallmo.system.studies.time_optimal): toppra vs numerical integration.

Reference numbers (0.3 m Lift from LIFT_Q0, from rest, end velocity free,
Table 3 torque limits, project dynamics):

* viscous friction k_f qd (the project's model): 0.131498 / 0.231962 / 0.349239 s
  for m3 = 40 / 90 / 130 kg;
* without friction: 0.231781 s for 90 kg - this is the independent 0.2318 s.
  The project's viscous friction (2 N.m.s/rad on q1, which is at its 1000 N.m
  limit all along) costs 0.18 ms (+0.078 %), so the independent number was
  computed without friction; with it the time is 0.2320 s to 4 digits.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from wallmo.robot.arrays import inverse_dynamics
from wallmo.robot.params import DEFAULT
from wallmo.operation.scenarios import LIFT_DISTANCE, LIFT_Q0
from wallmo.system.studies import time_optimal as to
from tests.optional import need

#: toppra grid for the tests.  Collocation on a uniform grid is first order in
#: the grid step: measured relative error vs the adaptive integration is
#: -3.4e-5 (N=100), -8.5e-6 (N=500), -1.2e-6 (N=2000) at 90 kg.
GRID = 500
#: Agreement asserted between the methods at GRID: 10x the measured
#: discretization error, and 50x tighter than the 0.5 % goal.
REL_TOL = 1e-4


def test_path_derivatives_match_finite_differences():
    h = 1e-5
    for s in (0.0 + h, 0.15, 0.3 - h):
        q, qs, qss = to.lift_joint_path(s)
        qp, qsp, _ = to.lift_joint_path(s + h)
        qm, qsm, _ = to.lift_joint_path(s - h)
        np.testing.assert_allclose(qs, (qp - qm) / (2 * h), atol=1e-8)
        np.testing.assert_allclose(qss, (qsp - qsm) / (2 * h), atol=1e-6)


def test_path_coefficients_reproduce_inverse_dynamics():
    p = DEFAULT.with_payload(90.0)
    for s, sd, sdd in ((0.0, 0.0, 3.0), (0.12, 1.7, 9.0), (0.3, 2.6, -4.0)):
        q, qs, qss = to.lift_joint_path(s, LIFT_Q0, p)
        m, c, g, f = to.path_coefficients(s, LIFT_Q0, p)
        tau = inverse_dynamics(q, qs * sd, qss * sd * sd + qs * sdd, p)
        np.testing.assert_allclose(m * sdd + c * sd * sd + g + f * sd, tau, rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("payload, expected", [(40.0, 0.131498), (90.0, 0.231962), (130.0, 0.349239)])
def test_integration_times(payload, expected):
    t = to.lift_time_optimal(payload, method="integration")
    assert t == pytest.approx(expected, abs=1e-6)


def test_90kg_time_and_the_independent_number():
    # Project dynamics (viscous friction included): 0.231962 s.
    t = to.lift_time_optimal(90.0, method="integration")
    assert t == pytest.approx(0.231962, abs=1e-6)
    # The independent 0.2318 s is reproduced only without friction (0.231781 s);
    # a toppra callback that includes k_f qd models it as k_f q' sd^2: 0.232002 s.
    assert round(to.lift_time_optimal(90.0, method="integration", friction="none"), 4) == 0.2318
    assert round(t, 4) == 0.2320
    assert to.lift_time_optimal(90.0, method="integration", friction="quadratic") == pytest.approx(
        0.232002, abs=1e-6)


def test_heavier_payload_is_slower():
    times = [to.lift_time_optimal(m, method="integration") for m in (40.0, 65.0, 90.0, 110.0, 130.0)]
    assert all(a < b for a, b in zip(times, times[1:]))


def test_end_at_rest_is_slower_than_end_free():
    free = to.lift_time_optimal(90.0, method="integration")
    rest = to.lift_time_optimal(90.0, method="integration", sd_end=0.0)
    assert rest == pytest.approx(0.270125, abs=1e-5)
    assert rest > free


def test_joint1_torque_is_the_active_limit():
    rows = to.limiting_joints(90.0, n=11)
    for t, s, sd, tau, active in rows:
        assert active == 0
        assert tau[0] == pytest.approx(DEFAULT.tau_max[0], rel=1e-9)
        assert abs(tau[1]) < 0.6 * DEFAULT.tau_max[1]
        assert abs(tau[2]) < 0.01 * DEFAULT.tau_max[2]
    # the max-velocity curve is far above the motion (no switching points needed)
    assert rows[-1][2] < 3.0 < 40.0 < to.max_velocity_curve(0.0, 90.0, sd_hi=1e4)


def test_bad_arguments():
    with pytest.raises(ValueError):
        to.lift_time_optimal(90.0, method="nope")
    with pytest.raises(ValueError):
        to.lift_time_optimal(90.0, friction="coulomb")


# --- toppra part -------------------------------------------------------------


@pytest.mark.parametrize("payload", [40.0, 90.0, 130.0])
def test_toppra_agrees_with_integration(payload):
    need("toppra")
    t_tp = to.lift_time_optimal(payload, grid=GRID, method="toppra")
    t_in = to.lift_time_optimal(payload, method="integration")
    assert t_tp == pytest.approx(t_in, rel=REL_TOL)


@pytest.mark.parametrize("friction, sd_end", [("none", None), ("quadratic", None), ("viscous", 0.0)])
def test_toppra_agrees_under_other_conditions(friction, sd_end):
    need("toppra")
    t_tp = to.lift_time_optimal(90.0, grid=GRID, friction=friction, sd_end=sd_end)
    t_in = to.lift_time_optimal(90.0, method="integration", friction=friction, sd_end=sd_end)
    assert t_tp == pytest.approx(t_in, rel=REL_TOL)


def test_toppra_profile_respects_the_torque_limits():
    need("toppra")
    p = DEFAULT.with_payload(90.0)
    t, s, sd, sdd = to._toppra_solve(0.3, LIFT_Q0, p, GRID, "viscous", None, return_profile=True)
    # toppra's collocation constraint: tau(s_i, sd_i, sdd_i) within limits at every grid point i < N
    tau = to.torques_along(s[:-1], sd[:-1], sdd, LIFT_Q0, p)
    ratio = np.abs(tau) / np.asarray(p.tau_max)
    assert ratio.max() <= 1 + 1e-6
    assert np.all(ratio[1:, 0] > 1 - 1e-4)   # joint 1 saturated along the path
    assert math.isclose(t, 0.231960, abs_tol=2e-6)


# --- the safe bound: able to stop inside the joint-limit guard's segment ------

#: Payloads the safe bound is reported for [kg].
SAFE_PAYLOADS = (40.0, 60.0, 90.0, 110.0, 130.0)


def test_guard_segment_ends_where_q2_reaches_its_margin():
    from wallmo.robot.kinematics import forward, inverse
    from wallmo.control.limits import MARGIN
    s_end = to.guard_segment_end()
    x0, y0, th0 = forward(LIFT_Q0)
    q = inverse((x0, y0 + s_end, th0), check_limits=False)
    # along the Lift from the study's start pose the first bound met is q2's upper range
    assert q[1] == pytest.approx(DEFAULT.q_max[1] - MARGIN[1], abs=1e-8)
    assert 0.3 < s_end < 0.5


@pytest.mark.parametrize("payload", SAFE_PAYLOADS)
def test_safe_bound_toppra_agrees_with_integration(payload):
    need("toppra")
    t_in = to.safe_lift_time_optimal(payload, method="integration")
    t_tp = to.safe_lift_time_optimal(payload, method="toppra")   # grid 2000: measured <= 6.4e-7 s apart
    assert abs(t_tp - t_in) <= 1e-5
    assert t_in >= to.lift_time_optimal(payload, method="integration") - 1e-12


@pytest.mark.parametrize("payload", [40.0, 90.0, 130.0])
def test_safe_motion_from_the_integration_agrees_with_toppra(payload):
    """The study's speed at 0.3 m and largest braking deceleration of the safe optimum come from
    the integration (no toppra needed); toppra's grid-2000 profile, where it is installed, gives
    them within 1e-5 and 1e-4 (measured 0.3-2.7e-6 and 0.2-1.3e-5 at 40-130 kg)."""
    need("toppra")
    sd_in, a_in = to.safe_motion_at(payload, LIFT_DISTANCE)
    sd_tp, a_tp = to.safe_motion_at(payload, LIFT_DISTANCE, method="toppra")
    assert sd_in == pytest.approx(sd_tp, rel=1e-5)
    assert a_in == pytest.approx(a_tp, rel=1e-4)


def test_safe_motion_at_40kg_passes_0_3m_on_its_stop():
    """At 40 kg the safe optimum brakes before 0.3 m, so it passes there at the stopping speed;
    at 130 kg it still accelerates there, below the stopping speed (integration only)."""
    assert to.safe_motion_at(40.0, LIFT_DISTANCE)[0] == to.stop_speed_at(40.0, LIFT_DISTANCE)
    assert to.safe_motion_at(130.0, LIFT_DISTANCE)[0] < to.stop_speed_at(130.0, LIFT_DISTANCE)
    with pytest.raises(ValueError):
        to.safe_motion_at(90.0, LIFT_DISTANCE, method="nope")


def test_safe_bound_brakes_before_the_lift_height_at_40kg():
    # At 40 kg the arm is fast enough that it must start braking for q2's range before
    # y0 + 0.3 m: ignoring the stop (end free) would give 0.131498 s, the safe bound is
    # 0.132016 s.  From 90 kg on the switch to braking lies beyond 0.3 m: the bounds agree.
    free = to.lift_time_optimal(40.0, method="integration")
    safe = to.safe_lift_time_optimal(40.0, method="integration")
    assert safe - free > 3e-4
    assert safe == pytest.approx(0.132016, abs=2e-6)
    assert to.safe_lift_time_optimal(90.0, method="integration") == pytest.approx(
        to.lift_time_optimal(90.0, method="integration"), abs=1e-9)


def test_safe_profile_stops_at_the_segment_end_within_the_limits():
    need("toppra")
    p = DEFAULT.with_payload(40.0)
    s_end = to.guard_segment_end()
    _, s, sd, sdd = to._toppra_solve(s_end, LIFT_Q0, p, 1000, "viscous", 0.0, return_profile=True)
    _, s_free, sd_free, _ = to._toppra_solve(0.3, LIFT_Q0, p, 1000, "viscous", None,
                                             return_profile=True)
    assert s[-1] == pytest.approx(s_end) and sd[-1] == 0.0
    # slower at 0.3 m than the free-end motion: it has begun to brake
    assert np.interp(0.3, s, sd) < sd_free[-1] - 0.3
    tau = to.torques_along(s[:-1], sd[:-1], sdd, LIFT_Q0, p)
    assert (np.abs(tau) / np.asarray(p.tau_max)).max() <= 1 + 1e-6


def test_a_shorter_segment_needs_more_time():
    # the stop constraint acts: with the segment's end 2 cm past 0.3 m the motion must brake early
    p = DEFAULT.with_payload(90.0)
    short = to._integrate(0.32, LIFT_Q0, p, "viscous", 0.0, at=0.3)[0]
    assert short > to.lift_time_optimal(90.0, method="integration") + 0.01
    assert short == pytest.approx(0.243235, abs=2e-6)
    assert to._integrate(0.32, LIFT_Q0, p, "viscous", 0.0, at=0.32)[0] == pytest.approx(
        to.lift_time_optimal(90.0, distance=0.32, method="integration", sd_end=0.0), abs=1e-12)


def test_safe_bound_refuses_a_height_beyond_the_segment():
    with pytest.raises(ValueError, match="segment"):
        to.safe_lift_time_optimal(90.0, distance=0.5, method="integration")
