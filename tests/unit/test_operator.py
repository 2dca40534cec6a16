"""The operator in the loop (wallmo.operation.operator) against a panel that follows the stick exactly.

The panel here is an ideal arm: each primitive's coordinate moves at alpha * s_max along
its path, one step after the stick (as the co-simulation's controller acts on the stick
it saw at the last exchange).  What the real arm adds is in tests/system/test_operator.py.
"""
from __future__ import annotations

import math

import pytest

from wallmo.operation import operator as op
from wallmo.operation import scenarios
from wallmo.operation.joystick import ALPHA_RATE_MAX, Profile

H = 1e-3
S_MAX = (1.5, 3.0, 3.0)
START = (0.6446, 1.6324, 0.14)      # x, y, theta of the install after its Slide's rise
RAIL_X, SEAT_Y = 0.75, 1.615


def run(operator: op.Operator, n: int, pose=START, lag: int = 1):
    """Close the loop over n steps; returns rows (t_out, mode, alpha, x, y, theta)."""
    pose = list(pose)
    coord = {1: 0, 2: 2, 3: 1}
    pending = [(operator.start()[0], 0.0)] * lag
    rows = []
    for k in range(n):
        t = k * H
        seen = (0.0, 0.0, 0.0) if k == 0 else tuple(pose)     # a master's 0.0 before the exchange
        mode, alpha, knob = operator.step(t, H, seen)
        m, a = pending.pop(0)
        if m in coord:
            pose[coord[m]] += a * S_MAX[m - 1] * H
        pending.append((mode, alpha))
        rows.append((t + H, mode, alpha, *pose))
    return rows


def test_does_nothing_before_it_has_seen_the_panel():
    o = op.Operator(RAIL_X, SEAT_Y, S_MAX)
    assert o.start() == (1, 0.0, 1.0)
    # the first step's input is what a master sends before its first exchange: not a pose
    assert o.step(0.0, H, (0.0, 0.0, 0.0)) == (1, 0.0, 1.0)
    assert o.seen(0.5) is None
    # with the panel seen, it pushes towards the rail (x must grow)
    assert o.step(H, H, START)[1] > 0.0


def test_reaches_every_target_and_ends_in_hold():
    rows = run(op.Operator(RAIL_X, SEAT_Y, S_MAX), 3000)
    t, mode, alpha, x, y, theta = rows[-1]
    assert mode == 0 and alpha == 0.0
    assert abs(x - RAIL_X) <= op.TOLERANCE[0] and abs(y - SEAT_Y) <= op.TOLERANCE[1]
    assert abs(theta) <= op.TOLERANCE[2]
    modes = [r[1] for r in rows]
    order = [m for i, m in enumerate(modes) if i == 0 or m != modes[i - 1]]
    assert order == [1, 2, 3, 0]


def test_the_hand_is_a_valid_joystick_profile():
    # Profile's rules: |d alpha/dt| <= ALPHA_RATE_MAX, mode changes only while alpha = 0
    rows = run(op.Operator(RAIL_X, SEAT_Y, S_MAX), 3000)
    Profile.from_rows([(0.0, 1, 0.0, 1.0)] + [(r[0], r[1], r[2], 1.0) for r in rows])
    rates = [abs(b[2] - a[2]) / H for a, b in zip(rows, rows[1:])]
    assert max(rates) <= ALPHA_RATE_MAX * (1 + 1e-9)
    assert max(rates) > 0.9 * ALPHA_RATE_MAX       # it does push as fast as a hand can


def test_moves_on_one_delay_after_the_panel_arrives():
    # the Move's x is within tolerance at t_arrive; the operator sees that `delay` later
    for delay in (0.1, 0.2, 0.4):
        rows = run(op.Operator(RAIL_X, SEAT_Y, S_MAX, delay=delay), 3000)
        arrive = next(r[0] for r in rows if abs(r[3] - RAIL_X) <= op.TOLERANCE[0])
        switch = next(r[0] for r in rows if r[1] == 2)
        assert delay <= switch - arrive <= delay + 0.05


@pytest.mark.parametrize("delay", [0.0, 0.2, 0.35])
def test_reaction_delay_acts_on_an_old_pose(delay):
    # Two operators see the same poses until t = 0.5 s, when one of the panels is moved by
    # hand; their sticks differ from the first output at or after 0.5 s + delay, not before.
    a, b = op.Operator(RAIL_X, SEAT_Y, S_MAX, delay), op.Operator(RAIL_X, SEAT_Y, S_MAX, delay)
    far, near = (0.5, START[1], START[2]), (RAIL_X - 0.02, START[1], START[2])
    first_diff = None
    for k in range(1200):
        t = k * H
        pose_a = (0.0, 0.0, 0.0) if k == 0 else far
        pose_b = pose_a if t < 0.5 - 1e-9 else near
        if a.step(t, H, pose_a) != b.step(t, H, pose_b) and first_diff is None:
            first_diff = t + H
    assert first_diff == pytest.approx(0.5 + delay + H * (delay == 0.0), abs=1e-9)


def test_internal_model_lets_it_go_faster_than_its_delay():
    # Without knowing what its hand did, an operator with a 0.2 s delay must creep (the loop
    # would oscillate); with it, the Move of 105 mm at an ideal arm takes well under a second.
    rows = run(op.Operator(RAIL_X, SEAT_Y, S_MAX), 3000)
    arrive = next(r[0] for r in rows if abs(r[3] - RAIL_X) <= op.TOLERANCE[0])
    assert arrive < 0.6
    overshoot = max(r[3] for r in rows) - RAIL_X
    assert overshoot < op.TOLERANCE[0]


def test_approach_speed_eases_off_near_the_target():
    v = [op.approach_speed(e, 1.5, 2.0) for e in (0.2, 0.05, 0.005, 0.0005, 0.0)]
    assert v[0] == pytest.approx(math.sqrt(2 * 2.0 * 0.2))
    assert v[2] == pytest.approx(op.GAIN * 0.005)
    assert all(a > b for a, b in zip(v, v[1:]))
    assert op.approach_speed(-10.0, 1.5, 2.0) == -1.5


def test_state_round_trip_resumes_bit_identically():
    a = op.Operator(RAIL_X, SEAT_Y, S_MAX)
    run(a, 700)
    b = op.Operator(RAIL_X, SEAT_Y, S_MAX)
    b.set_state(a.get_state())
    for k in range(700, 900):
        pose = (0.7 + k * 1e-5, START[1], START[2])
        assert a.step(k * H, H, pose) == b.step(k * H, H, pose)
    with pytest.raises(ValueError):
        b.set_state(a.get_state()[:-1])


@pytest.mark.parametrize("kwargs, match", [
    (dict(s_max=(1.5, 0.0, 3.0)), "s_max"), (dict(delay=-0.1), "delay"),
    (dict(delay=op.REACTION_DELAY_MAX + 1), "delay"), (dict(rail_x=math.nan), "rail_x")])
def test_bad_settings_are_refused(kwargs, match):
    args = dict(rail_x=RAIL_X, seat_y=SEAT_Y, s_max=S_MAX) | kwargs
    with pytest.raises(ValueError, match=match):
        op.Operator(**args)


def test_operator_scenario():
    sc = scenarios.get("operator")
    assert sc.s_max == scenarios.FULL_STICK_S_MAX
    assert sc.stop_time == pytest.approx(scenarios.get("install").stop_time / 2)
    assert sc.targets["rail_x"] == sc.operator.rail_x and sc.targets["seat_y"] == sc.operator.seat_y
    assert isinstance(sc.stick(), op.Operator) and sc.stick() is not sc.stick()
    install = scenarios.get("install")
    assert install.stick() is install.profile
    with pytest.raises(ValueError, match="reaction_delay"):
        scenarios.get("operator", reaction_delay=5.0)
