"""The robust strategy's path-speed planner (wallmo.control.pathspeed) and its use in the controller."""
from __future__ import annotations

import math

import numpy as np
import pytest

from wallmo import simulation
from wallmo.system.studies import cases as study_cases
from wallmo.analysis import summary
from wallmo.robot.params import DEFAULT
from wallmo.control.pathspeed import DEFAULT_TUNING, EffortModel, JointEffortConstraint, RobustPathSpeed, model_interval
from wallmo.robot.state import state_size

H = 1e-3


def test_effort_model_identifies_an_affine_effort():
    m = EffortModel(1000.0)
    for k in range(40):
        x = 0.5 * k
        m.update(x, 37.0 * x + 250.0)
    assert m.a == pytest.approx(37.0, rel=1e-6)
    assert m.b == pytest.approx(250.0, rel=1e-6)


def test_effort_model_keeps_a_while_b_drifts_without_excitation():
    """A constant sdd cannot tell a from b: the filter must put the drift into b.

    (Least squares with exponential forgetting, tried first, let a drift from
    -58 to -10 in 40 such steps of a fast Move at 40 kg, and the wrong bound
    then saturated the drives.)
    """
    m = EffortModel(1000.0)
    for k in range(20):
        m.update(0.5 * k, 40.0 * 0.5 * k + 300.0)
    a0 = m.a
    for k in range(200):       # sdd held at 10, gravity changes the effort by 1 N.m per step
        m.update(10.0, 40.0 * 10.0 + 300.0 + k)
    assert m.a == pytest.approx(a0, rel=0.1)
    assert m.b == pytest.approx(300.0 + 199, abs=0.2 * 199)


def _identified(a=50.0, b=200.0, tau_max=1000.0):
    c = JointEffortConstraint(tau_max)
    for k in range(10):
        x = 2.0 * k
        c.observe(x, a * x + b, False)
    assert c.identified()
    return c


@pytest.mark.parametrize("a", [50.0, -50.0])
def test_interval_edges_put_the_predicted_effort_at_rho_tau_max(a):
    c = _identified(a=a)
    x = 10.0
    lo, hi = c.interval(x, a * x + 200.0, False)
    rho_tm = DEFAULT_TUNING.rho * 1000.0
    assert sorted([a * lo + 200.0, a * hi + 200.0]) == pytest.approx([-rho_tm, rho_tm])


def test_unidentified_joint_does_not_bound():
    c = JointEffortConstraint(1000.0)
    assert c.interval(0.0, 100.0, False) == (-math.inf, math.inf)


@pytest.mark.parametrize("a, tau, x, expect_hi", [(50.0, 1000.0, 20.0, True),
                                                  (50.0, -1000.0, -20.0, False),
                                                  (-50.0, -1000.0, 20.0, True)])
def test_saturated_joint_backs_off_along_its_model(a, tau, x, expect_hi):
    c = _identified(a=a)
    lo, hi = c.interval(x, tau, True)
    if expect_hi:
        assert lo == -math.inf and hi == pytest.approx(x - DEFAULT_TUNING.backoff * abs(x))
    else:
        assert hi == math.inf and lo == pytest.approx(x + DEFAULT_TUNING.backoff * abs(x))


def test_saturated_joint_without_a_trusted_model_shrinks_sdd_towards_zero():
    c = JointEffortConstraint(1000.0)
    assert c.interval(8.0, 1000.0, True) == (-math.inf, 4.0)
    assert c.interval(-8.0, 1000.0, True) == (-4.0, math.inf)


def test_planner_follows_the_joystick_when_nothing_binds():
    p = RobustPathSpeed(DEFAULT.tau_max)
    sd = 0.0
    for _ in range(5):            # models unidentified, demand below the seed
        sdd = p.step(sd + 0.3 * H, sd, (0.0, 0.0, 0.0), (False,) * 3, H)
        assert p.free and sdd == pytest.approx(0.3)
        sd += sdd * H
    assert p.lead == 0


def test_planner_grows_sdd_geometrically_from_rest():
    p = RobustPathSpeed(DEFAULT.tau_max)
    got = [p.step(10.0, 0.0, (0.0, 0.0, 0.0), (False,) * 3, H) for _ in range(4)]
    t = DEFAULT_TUNING
    assert got == pytest.approx([t.seed, t.seed * t.growth, t.seed * t.growth ** 2,
                                 t.seed * t.growth ** 3])


#: An arm model's prediction of one joint's effort a sdd + b at the two ends of a payload interval
#: (the heavier end needs more effort per sdd and more against gravity).
PRED = ((40.0, 300.0), (44.0, 330.0))


def test_model_interval_holds_at_every_end_and_its_hull_at_some():
    rho_tm = DEFAULT_TUNING.rho * 1000.0
    lo, hi = model_interval(PRED, rho_tm, 0.1)
    assert all(-rho_tm - 1e-9 <= a * x + b <= rho_tm + 1e-9 for a, b in PRED for x in (lo, hi))
    assert hi == pytest.approx((rho_tm - 330.0) / 44.0) and lo == pytest.approx((-rho_tm - 330.0) / 44.0)
    lo, hi = model_interval(PRED, rho_tm, 0.1, outer=True)
    assert hi == pytest.approx((rho_tm - 300.0) / 40.0) and lo == pytest.approx((-rho_tm - 300.0) / 40.0)
    # a negative path inertia swaps the ends; an end below a_min bounds nothing
    assert model_interval(((-40.0, 300.0),), rho_tm, 0.1) == pytest.approx(
        ((300.0 - rho_tm) / 40.0, (300.0 + rho_tm) / 40.0))
    assert model_interval(((0.01, 300.0),), rho_tm, 0.1) == (-math.inf, math.inf)
    assert model_interval(((0.01, 300.0), (40.0, 300.0)), rho_tm, 0.1, outer=True) == (-math.inf, math.inf)


def test_unidentified_joint_is_bounded_by_the_arm_model():
    """Before the efforts have identified a joint, the arm model's bound at both ends of the
    payload interval holds (without a model such a joint does not bound)."""
    c = JointEffortConstraint(1000.0)
    assert c.interval(0.0, 300.0, False, PRED) == model_interval(PRED, DEFAULT_TUNING.rho * 1000.0,
                                                                 DEFAULT_TUNING.a_min * 1000.0)


def test_identified_path_inertia_stays_within_the_model_range():
    """Efforts that lag a jump of sdd identify a too small a (a drive's bound twice too loose); ones
    that overshoot it, too large: a is kept within the model's range over the payload interval,
    and the bound within the hull of the model's bounds."""
    rho_tm = DEFAULT_TUNING.rho * 1000.0
    for a_true, a_used in ((20.0, 40.0), (80.0, 44.0)):
        c = _identified(a=a_true, b=300.0)
        x = 10.0
        tau = a_true * x + 300.0
        lo, hi = c.interval(x, tau, False, PRED)
        b = tau - a_used * x
        out_lo, out_hi = model_interval(PRED, rho_tm, DEFAULT_TUNING.a_min * 1000.0, outer=True)
        assert hi == pytest.approx(min((rho_tm - b) / a_used, out_hi))
        assert lo == pytest.approx(max((-rho_tm - b) / a_used, out_lo))
        assert c.interval(x, tau, False) != (lo, hi)       # the identified model alone differs


def test_planner_first_step_jumps_to_a_share_of_the_model_bound():
    """With the arm model the first step is ``jump`` of its bound, not the blind seed; then the
    jerk limit paces sdd towards the bound (no growth cap) until the efforts identify a joint."""
    t = DEFAULT_TUNING
    p = RobustPathSpeed(DEFAULT.tau_max)
    model = (PRED, ((0.0, 0.0),), ((0.0, 0.0),))
    hi = model_interval(PRED, t.rho * DEFAULT.tau_max[0], t.a_min * DEFAULT.tau_max[0])[1]
    first = p.step(10.0, 0.0, (300.0, 0.0, 0.0), (False,) * 3, H, model)
    assert first == pytest.approx(t.jump * hi) and first > 10 * t.seed
    second = p.step(10.0, first * H, (300.0, 0.0, 0.0), (False,) * 3, H, model)
    assert first < second <= hi
    # the joystick's speed is never passed for the jump: a small demand is followed exactly
    q = RobustPathSpeed(DEFAULT.tau_max)
    assert q.step(0.1 * H, 0.0, (300.0, 0.0, 0.0), (False,) * 3, H, model) == pytest.approx(0.1)
    assert q.free


def test_robust_lift_starts_at_the_model_bound():
    """The interpolated 40 kg Lift at 4.32 m/s: the reference passes 0.01 m at 27 ms, where the
    planner that learnt the bound from the efforts alone took 32 ms, on the path."""
    case = study_cases.StudyCase("lift", 1, study_cases.BOUND_SPEED, 40.0)
    r = simulation.simulate_scenario(case.scenario(0.04, setpoint_mode=1), "robust")
    t = float(r["time"][int(np.argmax(r["s"] >= 0.01))])
    assert t <= 0.0275
    assert summary(r)["max_path_error_mm"] <= 0.05


def test_planner_state_round_trip():
    p = RobustPathSpeed(DEFAULT.tau_max)
    for k in range(30):
        p.step(1.0, 0.01 * k, (10.0 * k, -5.0 * k, 1.0), (False, k > 20, False), H)
    s = p.get_state()
    assert len(s) == state_size(RobustPathSpeed) == 3 * 9 + 10
    q = RobustPathSpeed(DEFAULT.tau_max)
    q.set_state(s)
    assert q.get_state() == s
    a = [p.step(2.0, 0.3, (300.0, 100.0, 5.0), (False,) * 3, H) for _ in range(5)]
    b = [q.step(2.0, 0.3, (300.0, 100.0, 5.0), (False,) * 3, H) for _ in range(5)]
    assert a == b


def test_robust_equals_nominal_when_no_drive_saturates():
    """The install scenario at operator speeds: bit-identical results."""
    a = simulation.simulate("install", "nominal")
    b = simulation.simulate("install", "robust")
    assert not any(np.any(a[f"sat{i}"]) for i in (1, 2, 3))
    for f in a.dtype.names:
        assert np.array_equal(a[f], b[f]), f


@pytest.mark.parametrize("payload", study_cases.PAYLOADS)
def test_robust_holds_the_paper_lift_for_every_payload(payload):
    """The paper's Lift (0.2 s stick ramp, 3 m/s): nominal leaves the path at 90 and 130 kg."""
    r = simulation.simulate("lift", "robust", payload=payload)
    s = summary(r)
    assert s["max_path_error_mm"] <= 1.5
    assert s["nan_values"] == 0
    assert all(s[f"end_stop_{i}_s"] == 0 for i in (1, 2, 3))


def test_robust_mode_change_waits_until_the_path_is_at_rest():
    from wallmo.control.controller import Controller, Inputs

    c = Controller("robust", s_max=(0.1, 3.0, 3.0))
    q, qd, tau, sat = (1.1, 0.8, 0.4708), (0.0,) * 3, (475.0, 865.0, 0.0), (False,) * 3
    c.step(0.0, H, Inputs(3, 0.0, 1.0, q, qd, tau, sat))
    for k in range(1, 4):
        c.step(k * H, H, Inputs(3, 1.0, 1.0, q, qd, tau, sat))
    assert c.s_dot > 0
    c.step(4 * H, H, Inputs(2, 0.0, 1.0, q, qd, tau, sat))     # the joystick switches to Slide
    assert c.mode == 3                                   # still braking along Lift
    for k in range(5, 40):
        c.step(k * H, H, Inputs(2, 0.0, 1.0, q, qd, tau, sat))
        if c.mode == 2:
            break
    assert c.mode == 2 and c.s == 0.0


def test_robust_never_exceeds_the_joystick_speed():
    """The operator's speed is a limit: the eased jerk limit lands on it, never past it."""
    for case in study_cases.cases():
        sc = case.scenario(0.3)          # Lift-up length from a nominal 0.3 s bound
        r = simulation.simulate_scenario(sc, "robust")
        top = sc.s_max[{"move": 0, "slide": 1, "lift": 2}[case.primitive]]
        assert np.max(np.abs(r["s_dot"])) <= top * (1 + 1e-12), case.name


def _affine_run(b_of, n, h=H, a=100.0):
    """The planner against joint 1 with the effort tau1 = a x + b_of(k) of the sdd x it commanded
    delay + 1 steps before (joints 2 and 3 unloaded), the joystick asking for far more than the
    bound allows; (sdd, the bound at the measured effort, lead, the limiting joint) per step."""
    tm = DEFAULT.tau_max
    planner = RobustPathSpeed(tm)
    sd, out = 0.0, []
    for k in range(n):
        x = planner.sdd[planner.delay]
        b = b_of(k)
        sdd = planner.step(100.0, sd, (a * x + b, 0.0, 0.0), (False, False, False), h)
        sd += sdd * h
        out.append((sdd, (DEFAULT_TUNING.rho * tm[0] - b) / a, planner.lead, planner.limit))
    return out


def test_planner_follows_a_slowly_moving_bound_without_lag():
    """A bound that moves by less than the jerk step per step is followed at once: the relaxation
    towards a looser bound (eta) is for jumps, which ring the drives, and a bound rising with the
    path speed is not one (it cost 1 ms of the 0.3 m Lift at 110 and 130 kg)."""
    run = _affine_run(lambda k: 500.0 - 0.5 * k, 300)
    lag = [hi - sdd for sdd, hi, _, _ in run[200:]]
    assert max(abs(v) for v in lag) < 1e-3        # eta alone trails by 1.5 x 0.005 per step


def test_planner_relaxes_towards_a_bound_that_jumps():
    """The bound jumps up by 3 (more than the jerk step, kappa (hi - lo) = 0.79): sdd moves eta of
    the way at first."""
    run = _affine_run(lambda k: 500.0 if k < 200 else 200.0, 260)
    before, hi_after = run[199][0], run[259][1]
    first = next(sdd for sdd, _, _, _ in run[200:] if sdd > before + 1e-9)
    assert hi_after - before > 2.9
    assert first - before <= DEFAULT_TUNING.eta * (hi_after - before) + 1e-9


@pytest.mark.parametrize("h", [0.5e-3, 1e-3, 2e-3])
def test_lead_shows_a_new_limiting_joint_after_dwell_seconds(h):
    """The time, not the number of steps, that a limiting joint must persist to be shown."""
    run = _affine_run(lambda k: 500.0, int(0.2 / h), h=h)
    first = next(k for k, r in enumerate(run) if r[3] == 1)
    assert all(r[3] == 1 for r in run[first:])
    shown = next(k for k, r in enumerate(run) if r[2] == 1)
    assert (shown - first + 1) * h == pytest.approx(DEFAULT_TUNING.dwell, abs=0.51 * h)
