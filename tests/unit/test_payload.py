"""The payload interval identified online (wallmo.control.payload) and the guard's budget narrowed to it."""
from __future__ import annotations

import pytest

from wallmo.control import limits, payload
from wallmo.operation import scenarios
from wallmo import simulation
from wallmo.control.controller import Controller, Inputs
from wallmo.robot.dynamics import arm_model
from wallmo.robot.kinematics import forward, inverse
from wallmo.robot.params import DEFAULT, PAYLOAD_RANGE
from wallmo.control.primitives import LIFT
from wallmo.operation.scenarios import LIFT_Q0
from wallmo.system.studies.cases import START

H = 1e-3
POSES = [LIFT_Q0, *START.values()]
NOSAT = (False, False, False)
REST = (0.0, 0.0, 0.0)


def holding(q, m):
    """The drives' efforts that hold joints q at rest with an m kg payload [N.m, N, N.m]."""
    return arm_model(DEFAULT.with_payload(m)).gravity(*q)


@pytest.mark.parametrize("q", POSES)
@pytest.mark.parametrize("m", [40.0, 57.3, 90.0, 112.0, 130.0])
def test_the_interval_holds_the_payload_and_is_narrow(q, m):
    lo, hi = payload.payload_interval(q, holding(q, m))
    assert PAYLOAD_RANGE[0] <= lo <= m <= hi <= PAYLOAD_RANGE[1]
    assert hi - lo <= 14.0


@pytest.mark.parametrize("m", [45.0, 90.0, 125.0])
def test_efforts_off_by_the_tolerance_still_hold_the_payload(m):
    q = LIFT_Q0
    tau = holding(q, m)
    for sign in (1.0, -1.0):
        off = [t + sign * 0.99 * payload.EFFORT_TOL * tm for t, tm in zip(tau, DEFAULT.tau_max)]
        lo, hi = payload.payload_interval(q, off)
        assert lo <= m <= hi


def test_efforts_no_payload_fits_give_no_interval():
    assert payload.payload_interval(LIFT_Q0, REST) is None                      # nothing held
    assert payload.payload_interval(LIFT_Q0, holding(LIFT_Q0, 250.0)) is None   # far too heavy


def test_the_first_sample_at_rest_identifies_the_payload():
    """Before its first sample the arm counts as at rest at zero speed (a plant starts at rest),
    so the first sample at rest identifies; one that moves does not, nor does the next."""
    est = payload.PayloadEstimate()
    est.observe(LIFT_Q0, REST, holding(LIFT_Q0, 60.0), NOSAT, H)
    assert est.interval[0] <= 60.0 <= est.interval[1] and est.interval != PAYLOAD_RANGE
    est.reset()
    moving = (0.0, 2 * payload.QD_REST, 0.0)
    est.observe(LIFT_Q0, moving, holding(LIFT_Q0, 60.0), NOSAT, H)
    est.observe(LIFT_Q0, REST, holding(LIFT_Q0, 60.0), NOSAT, H)
    assert est.interval == PAYLOAD_RANGE


def test_the_estimate_needs_two_samples_at_rest_after_a_motion_and_falls_back_to_the_range():
    est = payload.PayloadEstimate()
    tau = holding(LIFT_Q0, 60.0)
    est.observe(LIFT_Q0, (0.0, 2 * payload.QD_REST, 0.0), tau, NOSAT, H)   # moving: nothing learnt
    assert est.interval == PAYLOAD_RANGE
    est.observe(LIFT_Q0, REST, tau, NOSAT, H)
    assert est.interval == PAYLOAD_RANGE                # one sample: could be a speed reversal
    est.observe(LIFT_Q0, REST, tau, NOSAT, H)
    assert est.interval[0] <= 60.0 <= est.interval[1] and est.interval != PAYLOAD_RANGE
    est.observe(LIFT_Q0, (0.0, 0.05, 0.0), (0.0, 0.0, 0.0), NOSAT, H)   # moving: nothing learnt
    assert est.interval[0] <= 60.0 <= est.interval[1]
    for sat in (NOSAT, (True, False, False)):
        est.observe(LIFT_Q0, REST, tau, sat, H)
    assert est.interval[0] <= 60.0 <= est.interval[1]   # a saturated drive's effort is not its load
    est.observe(LIFT_Q0, REST, REST, NOSAT, H)
    est.observe(LIFT_Q0, REST, REST, NOSAT, H)             # at rest, but no payload fits
    assert est.interval == PAYLOAD_RANGE
    stop = (LIFT_Q0[0], DEFAULT.q_max[1], LIFT_Q0[2])    # held by the end stop, not the drive
    for _ in range(3):
        est.observe(stop, REST, holding(stop, 60.0), NOSAT, H)
    assert est.interval == PAYLOAD_RANGE


def test_the_estimate_is_saved_and_restored():
    est = payload.PayloadEstimate()
    for _ in range(2):
        est.observe(LIFT_Q0, REST, holding(LIFT_Q0, 70.0), NOSAT, H)
    other = payload.PayloadEstimate()
    other.set_state(est.get_state())
    assert other.interval == est.interval and other.resting


@pytest.mark.parametrize("m", [40.0, 90.0, 130.0])
def test_the_controller_identifies_the_payload_at_rest_before_the_lift(m):
    """The controller is not told the payload; at rest before the primitive its measured
    efforts give it, and the robust strategy's guard gets that interval."""
    ctrl = Controller("robust", s_max=(1.5, 3.0, 3.0))
    assert ctrl.payload.interval == PAYLOAD_RANGE
    tau = holding(LIFT_Q0, m)
    # the first step's inputs are the zeros before the first exchange; the second's identify
    for k in range(2):
        ctrl.step(k * H, H, Inputs(3, 0.0, 1.0, LIFT_Q0, REST, tau, NOSAT, H))
    lo, hi = ctrl.payload.interval
    assert lo <= m <= hi and hi - lo <= 10.0
    ctrl.reset()
    assert ctrl.payload.interval == PAYLOAD_RANGE


def test_a_light_payload_brakes_harder_than_the_whole_range():
    """The budget at the identified interval's ends is larger than at the range's worse end
    (the old guard's), and no larger than the budget with the payload known exactly."""
    xe0 = forward(LIFT_Q0)
    s_lo, s_hi = limits.path_interval(LIFT, xe0)
    for s in (0.1, 0.3, s_hi - 1e-3):
        full = limits.path_brake(LIFT, s, 3.0, xe0, 1.0)[0]
        light = limits.path_brake(LIFT, s, 3.0, xe0, 1.0, payloads=(40.0, 45.0))[0]
        exact = limits.path_brake(LIFT, s, 3.0, xe0, 1.0, payloads=(40.0, 40.0))[0]
        assert full * 1.5 < light <= exact
        assert limits.path_brake(LIFT, s, 3.0, xe0, 1.0, payloads=PAYLOAD_RANGE)[0] == full


def test_the_robust_guard_brakes_within_the_identified_interval_and_leaves_room_to_build_up():
    """The robust strategy brakes for the segment's end within the identified interval's efforts,
    so a light panel handed a light interval gets further up the Lift; and its demand guard
    leaves room for a brake that builds up over DEMAND_RISE, so the last resort finds nothing to
    clip (the efforts here are those of an arm at rest: the planner identifies no bound from
    them, and the arm model's bound at the interval handed shapes the path, at the whole range
    4.7 m/s^2 of its heavier end, so that Lift comes to rest after about 0.58 s)."""
    from wallmo.control.strategies.robust import Robust

    xe0 = forward(LIFT_Q0, DEFAULT)
    s_lo, s_hi = limits.path_interval(LIFT, xe0)
    paths = []
    for payloads in (PAYLOAD_RANGE, (40.0, 45.0)):
        law = Robust(DEFAULT)
        law.reset()
        u = Inputs(3, 1.0, 1.0, LIFT_Q0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (False,) * 3, payloads)
        s, sd, out = 0.0, 0.0, []
        for _ in range(650):
            q = inverse(LIFT.pose(s, xe0), check_limits=False)
            step = law.path_step(LIFT, xe0, s, sd, 4.32, H, u._replace(q=q))
            # the last resort at the interval's budget passes the planner's step unchanged
            assert limits.guard_path(LIFT, s_prev=s, lead=step.lead, s=step.s, s_dot=step.s_dot,
                                     xe0=xe0, h=H, q=q, payloads=payloads,
                                     shares=law.shares)[1:] == (step.s, step.s_dot)
            s, sd = step.s, step.s_dot
            out.append(s)
        assert s_lo <= s <= s_hi and abs(sd) < 1e-6     # (all but) at rest inside the segment
        paths.append(out)
    whole, light = paths
    # the light interval passes 0.3 m sooner
    assert min(k for k, s in enumerate(light) if s >= 0.3) < min(k for k, s in enumerate(whole) if s >= 0.3)


def _guarded_lift_time(accel: float, payloads) -> float:
    """Time [s] to 0.3 m up the paper's Lift of a reference that accelerates at ``accel``
    [m/s^2] towards the stick's 4.32 m/s, passed through the guard as the robust strategy's
    last resort is (the arm where the reference is): the guard's own cost, without the drives."""
    xe0 = forward(LIFT_Q0)
    s = sd = 0.0
    for k in range(1000):
        q = inverse(LIFT.pose(s, xe0), check_limits=False)
        proposed = min(sd + accel * H, 4.32)
        _, s_new, sd_new = limits.guard_path(LIFT, s_prev=s, lead=0, s=s + proposed * H, s_dot=proposed,
                                             xe0=xe0, h=H, q=q, payloads=payloads)
        if s_new >= scenarios.LIFT_DISTANCE:
            return (k + (scenarios.LIFT_DISTANCE - s) / (s_new - s)) * H
        s, sd = s_new, sd_new
    raise AssertionError("the guarded reference never reached 0.3 m")


@pytest.mark.parametrize("m", [40.0, 60.0])
def test_the_guard_alone_costs_little_against_the_safe_bound(m):
    """With the acceleration of the free optimum (the constant one that reaches 0.3 m at t*),
    braking within the identified interval's efforts reaches 0.3 m within 1.02 t*_safe
    (measured 1.011x at 40 kg, 1.003x at 60); the whole range's budget took 1.097x and 1.032x."""
    from wallmo.system.studies import time_optimal as to

    free = to.lift_time_optimal(m, method="integration")
    safe = to.safe_lift_time_optimal(m, method="integration")
    interval = payload.payload_interval(LIFT_Q0, holding(LIFT_Q0, m))
    accel = 2 * scenarios.LIFT_DISTANCE / free ** 2
    assert _guarded_lift_time(accel, interval) <= 1.02 * safe
    if m == 40.0:
        assert _guarded_lift_time(accel, PAYLOAD_RANGE) > 1.05 * safe     # the old budget


@pytest.mark.parametrize("seed", range(12))
def test_random_sessions_never_narrow_past_the_payload(seed):
    """Random operator sessions (strokes, reversals, pauses, mode changes; tests/profiles.py)
    on the core simulation: every interval the robust controller holds contains the payload,
    and it is narrowed from the first rests on."""
    import random

    from ..profiles import random_scenario

    rng = random.Random(seed)
    m = rng.uniform(*PAYLOAD_RANGE)
    sc = random_scenario(rng, 1.5, m)
    seen = []
    original = payload.PayloadEstimate.observe

    def observe(self, *args):
        original(self, *args)
        seen.append(self.interval)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(payload.PayloadEstimate, "observe", observe)
        simulation.simulate_scenario(sc, "robust")
    assert all(lo <= m <= hi for lo, hi in seen), (m, sorted(set(seen)))
    assert seen[0] != PAYLOAD_RANGE
