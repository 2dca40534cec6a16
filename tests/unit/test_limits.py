"""The joint-limit guard (wallmo.control.limits): safe workspace, path segment, braking, lead."""
from __future__ import annotations

import math

import numpy as np
import pytest

from wallmo.control import limits
from wallmo.robot.arrays import inverse_dynamics
from wallmo.control.controller import Controller, Inputs
from wallmo.robot.kinematics import forward, inverse, solve_jacobian
from wallmo.robot.params import DEFAULT, PAYLOAD_RANGE
from wallmo.control.primitives import BY_MODE, LIFT, MOVE, SLIDE
from wallmo.operation.scenarios import INSTALL_Q0, LIFT_Q0
from wallmo.control.strategies.robust import SHARE_TRUSTED

H = 1e-3
PRIMS = (MOVE, SLIDE, LIFT)


def joints(prim, s, xe0):
    return inverse(prim.pose(s, xe0), check_limits=False)


@pytest.mark.parametrize("prim", PRIMS, ids=lambda p: p.name)
def test_path_segment_ends_where_a_bound_becomes_active(prim):
    xe0 = forward(LIFT_Q0)
    lo, hi = limits.path_interval(prim, xe0)
    assert lo < 0 < hi
    for end in (lo, hi):
        v = limits.violations(joints(prim, end, xe0))
        assert max(v) == pytest.approx(0.0, abs=1e-6)         # one bound is just reached
    for s in np.linspace(lo, hi, 101):                           # and none is passed inside
        assert limits.inside(joints(prim, s, xe0))
    for end, outward in ((lo, -1e-4), (hi, 1e-4)):
        assert not limits.inside(joints(prim, end + outward, xe0))


def test_workspace_keeps_the_margin_and_the_load_bound():
    q = list(LIFT_Q0)
    assert limits.inside(q)
    q[1] = DEFAULT.q_max[1] - limits.MARGIN[1] / 2
    assert not limits.inside(q)                                  # inside Table 3, inside the margin
    load = limits.gravity_load((0.0, 1.2, 1.5))
    assert max(load) > 1                                         # the heavy end cannot hold this pose
    for q0 in (LIFT_Q0, INSTALL_Q0):                             # the scenarios start in the workspace
        assert limits.inside(q0)


def test_a_start_in_the_margin_may_only_move_back():
    q0 = (1.2, DEFAULT.q_max[1] - limits.MARGIN[1] / 2, LIFT_Q0[2])   # only q2's margin is violated
    assert [v > 0 for v in limits.violations(q0)] == [i == 4 for i in range(9)]
    xe0 = forward(q0)
    lo, hi = limits.path_interval(LIFT, xe0)
    rate = solve_jacobian(q0, LIFT.tangent(0.0, xe0))[1]
    assert rate > 0                                              # lifting extends q2
    assert hi == pytest.approx(0.0, abs=1e-9) and lo < -0.1      # deeper is blocked, back is free
    _, s, sd = limits.guard_path(LIFT, s_prev=0.0, lead=0, s=0.01 * H, s_dot=0.01, xe0=xe0, h=H, q=q0)
    assert s == pytest.approx(0.0, abs=1e-9) and sd == pytest.approx(0.0, abs=1e-6)
    assert limits.guard_path(LIFT, s_prev=0.0, lead=0, s=-0.2 * H, s_dot=-0.2, xe0=xe0, h=H,
                             q=q0) == (0, -0.2 * H, -0.2)


def test_safe_steps_pass_unchanged():
    xe0 = forward(LIFT_Q0)
    for prim in PRIMS:
        for sd in (0.05, -0.05, 0.0):
            assert limits.guard_path(prim, s_prev=0.0, lead=2, s=sd * H, s_dot=sd, xe0=xe0, h=H, q=LIFT_Q0,
                                     p=DEFAULT, s_dot_stick=sd) == (2, sd * H, sd)


@pytest.mark.parametrize("prim, sd0", [(LIFT, 3.0), (LIFT, -3.0), (SLIDE, 3.0), (SLIDE, -3.0),
                                       (MOVE, 1.5), (MOVE, -1.5)], ids=lambda x: getattr(x, "name", x))
def test_guarded_path_brakes_within_its_budget_and_stops_at_the_boundary(prim, sd0):
    """Kinematic check (the arm is where the reference is): from s = 0 at the stick's speed
    the guarded path never passes the segment's end, ends there at rest, and never brakes
    harder than the drives' budget at either payload end."""
    xe0 = forward(LIFT_Q0)
    lo, hi = limits.path_interval(prim, xe0)
    end = hi if sd0 > 0 else lo
    s, sd = 0.0, 0.0
    worst = 0.0
    for _ in range(20000):
        q = joints(prim, s, xe0)
        lead, s_new, sd_new = limits.guard_path(prim, s_prev=s, lead=1, s=s + sd0 * H, s_dot=sd0, xe0=xe0,
                                                h=H, q=q, p=DEFAULT, s_dot_stick=sd0)
        assert (s_new - end) * math.copysign(1, sd0) <= 1e-12
        if lead == 0 and sd_new * sd > 0 and abs(sd_new) < abs(sd):     # braking
            a = (abs(sd) - abs(sd_new)) / H
            budget, _ = limits.path_brake(prim, s, abs(sd), xe0, math.copysign(1, sd0))
            if abs(sd) > 10 * budget * H:       # the last few steps, below 10 a h, may brake harder
                worst = max(worst, a / budget)
        s, sd = s_new, sd_new
        if sd == 0.0:
            break
    assert s == pytest.approx(end, abs=1e-6) and sd == 0.0
    assert 0.9 < worst <= 1.0 + 1e-3


@pytest.mark.parametrize("rise", [0.005, 0.02, 0.05])
@pytest.mark.parametrize("a", [5.0, 20.0, 60.0])
def test_a_brake_built_up_over_rise_stops_within_the_room(a, rise):
    """From stop_speed(a, room, h + rise), a brake that grows by a h / rise per step of h up to a
    (never more) stops within the room, and that cap is below the one with rise 0."""
    for room in (1e-4, 1e-3, 0.01, 0.1, 1.0):
        v = limits.stop_speed(a, room, H + rise)
        assert v <= limits.stop_speed(a, room, H)
        s, k = 0.0, 0
        while v > 0.0:
            k += 1
            v = max(0.0, v - min(a, a * k * H / rise) * H)
            s += v * H
        assert s <= room * (1 + 1e-12)


@pytest.mark.parametrize("shares", [None, (SHARE_TRUSTED,) * 3])
@pytest.mark.parametrize("prim, sd0", [(LIFT, 3.0), (SLIDE, -3.0), (MOVE, 1.5)],
                         ids=lambda x: getattr(x, "name", x))
def test_the_guard_with_rise_caps_below_the_one_without(prim, sd0, shares):
    """Along a path guarded with rise > 0 (the robust strategy's demand guard), the guard
    without rise (its last resort) passes every step unchanged, and the path still ends at
    rest inside the segment."""
    xe0 = forward(LIFT_Q0)
    lo, hi = limits.path_interval(prim, xe0)
    end = hi if sd0 > 0 else lo
    s = 0.0
    for _ in range(20000):
        q = joints(prim, s, xe0)
        _, s_new, sd_new = limits.guard_path(prim, s_prev=s, lead=0, s=s + sd0 * H, s_dot=sd0, xe0=xe0,
                                             h=H, q=q, s_dot_stick=sd0, rise=0.02, shares=shares)
        assert limits.guard_path(prim, s_prev=s, lead=0, s=s_new, s_dot=sd_new, xe0=xe0, h=H,
                                 q=q, shares=shares)[1:] == (s_new, sd_new)
        assert (s_new - end) * math.copysign(1, sd0) <= 1e-12
        s = s_new
        if abs(sd_new) < 1e-9:
            break
    assert s == pytest.approx(end, abs=1e-6)


@pytest.mark.parametrize("prim", PRIMS, ids=lambda p: p.name)
@pytest.mark.parametrize("direction", [1.0, -1.0])
def test_braking_budget_is_within_the_drive_limits_by_inverse_dynamics(prim, direction):
    """path_brake's deceleration, fed to the full inverse dynamics along the path at both
    payload ends and a range of speeds, needs at most BRAKE_SHARE of each drive's leftover."""
    xe0 = forward(LIFT_Q0)
    lo, hi = limits.path_interval(prim, xe0)
    eps = 1e-6
    for s in np.linspace(lo, hi, 7):
        q = joints(prim, s, xe0)
        r = np.array(solve_jacobian(q, prim.tangent(s, xe0)))
        dr = (np.array(solve_jacobian(joints(prim, s + eps, xe0), prim.tangent(s + eps, xe0)))
              - np.array(solve_jacobian(joints(prim, s - eps, xe0), prim.tangent(s - eps, xe0)))) / (2 * eps)
        for speed in (0.0, 0.5, 1.5):
            a, _ = limits.path_brake(prim, s, speed, xe0, direction)
            for m3 in PAYLOAD_RANGE:
                p = DEFAULT.with_payload(m3)
                sd = direction * speed
                qd = r * sd
                qdd = r * (-direction * a) + dr * sd * sd
                tau = inverse_dynamics(q, qd, qdd, p) - p.k_f * qd          # friction helps; not budgeted
                tau0 = inverse_dynamics(q, qd, dr * sd * sd, p) - p.k_f * qd
                for i in range(3):
                    left = DEFAULT.tau_max[i] - abs(tau0[i])
                    assert abs(tau[i]) <= abs(tau0[i]) + limits.BRAKE_SHARE * max(left, 0) + 1e-6 \
                        or abs(tau[i]) <= DEFAULT.tau_max[i]


def test_a_leading_joint_is_dropped_while_the_stick_is_faster_than_the_cap():
    xe0 = forward(LIFT_Q0)
    lo, hi = limits.path_interval(LIFT, xe0)
    s_prev = hi - 0.01                                           # 1 cm before the end
    q = joints(LIFT, s_prev, xe0)
    lead, s, sd = limits.guard_path(LIFT, s_prev=s_prev, lead=1, s=s_prev + 0.2 * H, s_dot=0.2, xe0=xe0,
                                    h=H, q=q, p=DEFAULT, s_dot_stick=3.0)
    assert lead == 0 and 0.2 < sd < 1.0                          # the guard leads, at its cap
    lead, s, sd = limits.guard_path(LIFT, s_prev=s_prev, lead=1, s=s_prev + 0.02 * H, s_dot=0.02, xe0=xe0,
                                    h=H, q=q, p=DEFAULT, s_dot_stick=0.03)
    assert (lead, sd) == (1, 0.02)                               # a slow stick: the joint may lead


def test_measured_joints_running_ahead_slow_the_path():
    xe0 = forward(LIFT_Q0)
    lo, hi = limits.path_interval(LIFT, xe0)
    q_ref = joints(LIFT, 0.0, xe0)
    ahead = (q_ref[0], DEFAULT.q_max[1] - limits.MARGIN[1] - 1e-4, q_ref[2])   # q2 nearly at its margin
    _, _, sd_ref = limits.guard_path(LIFT, s_prev=0.0, lead=0, s=1.0 * H, s_dot=1.0, xe0=xe0, h=H, q=q_ref)
    _, _, sd_meas = limits.guard_path(LIFT, s_prev=0.0, lead=0, s=1.0 * H, s_dot=1.0, xe0=xe0, h=H, q=ahead)
    assert sd_ref == 1.0 and 0 < sd_meas < 0.2


@pytest.mark.parametrize("mode, alpha", [(1, 1.0), (1, -1.0), (2, 1.0), (2, -1.0), (3, 1.0), (3, -1.0)])
@pytest.mark.parametrize("strategy", ["nominal", "paper", "robust"])
def test_controller_reference_never_leaves_the_segment(mode, alpha, strategy):
    """The controller on a synthetic arm that follows its reference exactly, full stick for 3 s:
    the reference stops at the segment's end and comes back when the stick reverses."""
    ctrl = Controller(strategy, s_max=(1.5, 3.0, 3.0))
    q, zero = LIFT_Q0, (0.0, 0.0, 0.0)
    ctrl.step(0.0, H, Inputs(mode, 0.0, 1.0, q, zero, zero, (0, 0, 0)))
    ctrl.step(0.0, H, Inputs(mode, 0.0, 1.0, q, zero, zero, (0, 0, 0)))
    lo, hi = limits.path_interval(BY_MODE[mode], ctrl.xe0)
    seen = []
    for k in range(3000 + 3000):
        a = alpha if k < 3000 else -alpha
        ctrl.step(k * H, H, Inputs(mode, a, 1.0, q, zero, zero, (0, 0, 0)))
        assert lo - 1e-12 <= ctrl.s <= hi + 1e-12
        q = inverse((ctrl.x_ref, ctrl.y_ref, ctrl.theta_ref))   # Table 3 check inside
        seen.append(ctrl.s)
    end = hi if alpha > 0 else lo
    assert max(abs(v - end) for v in seen[2500:3000]) < 1e-6      # held at the end
    assert abs(seen[-1] - end) > 0.05                            # and moved back


def test_robust_guard_shares_follow_the_model_error_and_are_held_while_braking():
    """Robust's guards budget SHARE_TRUSTED of what a drive has left where the arm model explains the
    drive's effort, BRAKE_SHARE from ERROR_TOL of its limit unexplained (linear in between), and hold
    the shares from the step the guard first brakes the demand, whatever the efforts do then."""
    from wallmo.control.strategies.robust import ERROR_TOL, Robust

    law = Robust(DEFAULT)
    law.reset()
    assert law._shares() == (SHARE_TRUSTED,) * 3
    tm = DEFAULT.tau_max
    law.unexplained = (ERROR_TOL * tm[0], 0.0, 0.5 * ERROR_TOL * tm[2])
    shares = law._shares()
    assert shares[0] == pytest.approx(limits.BRAKE_SHARE) and shares[1] == SHARE_TRUSTED
    assert shares[2] == pytest.approx(0.5 * (SHARE_TRUSTED + limits.BRAKE_SHARE))
    law.reset()
    xe0 = forward(LIFT_Q0, DEFAULT)
    s, sd, held = 0.0, 0.0, None
    for k in range(400):
        q = inverse(LIFT.pose(s, xe0), check_limits=False)
        # efforts that drift away from the model: the unexplained efforts keep growing
        tau = (0.5 * k, 2.0 * k, 0.2 * k)
        u = Inputs(3, 1.0, 1.0, q, (0.0, 0.0, 0.0), tau, (False,) * 3, (40.0, 45.0))
        step = law.path_step(LIFT, xe0, s, sd, 4.32, H, u)
        if law.latched and held is None:
            held = law.shares
            assert held == law._shares()     # the shares of the step that first braked
        if held is not None:
            assert law.shares == held
        s, sd = step.s, step.s_dot
    assert held is not None and law._shares() != held
