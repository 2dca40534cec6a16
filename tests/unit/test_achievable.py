"""The achievable Lift (wallmo.system.studies.achievable): the lower bound's latency comes from the loop,
and the optimizer returns a feasible profile no slower than where it started."""
from __future__ import annotations

import math

import numpy as np
import pytest

from wallmo import analysis, simulation
from wallmo.operation.scenarios import LIFT_DISTANCE, STEP
from wallmo.system.studies import achievable as ac
from wallmo.system.studies import time_optimal as to
from tests.optional import need


@pytest.mark.parametrize("mode", [0, 1])
@pytest.mark.parametrize("step", [STEP, 0.5e-3])
def test_the_plant_first_acts_two_steps_after_a_stick_that_moves_at_t0(mode, step):
    # the controller ignores its first step's inputs (zeros under Jacobi stepping), and its
    # first reference is held by the plant one exchange later
    assert ac.structural_latency(mode, step=step) == pytest.approx(2 * step, abs=1e-12)


def test_the_lower_bound_is_below_robust_and_adds_the_latency():
    b = ac.lower_bound(40.0, 1)
    assert b["lower"] == pytest.approx(b["safe"] + 2 * STEP)
    d = simulation.simulate_scenario(ac.lift_case(40.0, 1, 0.17), "robust")
    assert b["lower"] <= analysis.lift_time(d)


def test_a_played_profile_reproduces_the_run_it_was_taken_from():
    d = simulation.simulate_scenario(ac.lift_case(60.0, 0, 0.05), "robust")
    run, _ = ac.run_profile(ac.robust_profile(60.0, 0, 0.05), 60.0, 0, 0.05)
    assert np.array_equal(run.data["s_dot"], d["s_dot"])
    assert np.allclose(run.data["y"], d["y"], atol=1e-5)


def test_the_braking_plan_from_the_cap_passes_0_3_m_no_faster_than_asked():
    for s, sd in ((0.20, 4.0), (0.25, 4.2), (0.29, 3.95)):
        a = ac.brake_cap(s, sd, (LIFT_DISTANCE, 3.9), 30.0, 3000.0, 150.0)
        sd1 = sd + a * STEP
        plan, v = ac.braking_plan(s + sd1 * STEP, sd1, a - 3000.0 * STEP, 30.0, 3000.0, LIFT_DISTANCE)
        assert v <= 3.9 + 1e-9


def test_the_optimized_profile_is_feasible_and_not_slower_than_its_warm_start():
    # a tiny problem: robust's own run at 40 kg, corrected on four knots; scaled to 0.9, since
    # robust itself lets joint 1 touch its limit in a few samples, which the optimizer refuses
    base = 0.9 * ac.robust_profile(40.0, 1, 0.17)
    out = ac.optimize(base, 40.0, 1, maxiter=3, knots=(0.05, 0.05, 0.0))
    v_stop = to.stop_speed_at(40.0, LIFT_DISTANCE)
    rerun, _ = ac.run_profile(out["sdd"], 40.0, 1, (len(base) + 2) * STEP)
    assert ac.feasible(rerun, v_stop)
    assert not rerun.saturated and rerun.path_error <= ac.PATH_ERROR_MAX
    assert rerun.sd_ref <= v_stop and rerun.sd_panel <= v_stop
    assert rerun.t_lift <= out["warm"].t_lift
    assert math.isfinite(rerun.t_lift_sampled)


def test_the_stopping_speed_is_where_the_safe_optimum_passes_0_3_m_when_it_brakes_before():
    # at 40 kg the safe optimum brakes from about 0.27 m, so it passes 0.3 m on the curve;
    # toppra's profile is the independent check
    need("toppra")
    v = to.stop_speed_at(40.0, LIFT_DISTANCE)
    sd_40, a_40 = to.safe_motion_at(40.0, LIFT_DISTANCE, grid=400, method="toppra")
    assert v == pytest.approx(sd_40, rel=2e-3)
    assert to.stop_speed_at(130.0, LIFT_DISTANCE) > to.safe_motion_at(130.0, LIFT_DISTANCE, grid=400,
                                                                      method="toppra")[0]
    # the stop's largest deceleration from the integration, as toppra's profile has it
    assert to.safe_brake_max(40.0) == pytest.approx(a_40, rel=1e-2)


@pytest.mark.long
@pytest.mark.parametrize("payload", [40.0, 60.0])
def test_with_the_payload_known_the_interpolated_lift_meets_1_05x_of_the_safe_bound(payload):
    # the oracle's motion is feasible (no saturation, on its path, able to stop at 0.3 m as the
    # bound asks) and no faster than the lower bound; about 20-30 s each
    row = ac.achievable(payload, 1, refine=0)
    assert row["feasible"]
    assert row["lower"] <= row["best"].t_lift <= row["best"].t_lift_sampled
    assert row["best"].t_lift_sampled <= 1.05 * row["safe"]
