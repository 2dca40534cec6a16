"""The plant's communication step: any h > 0, h_int only bounds the RK4 substep."""
import math

import numpy as np
import pytest

from wallmo.operation import scenarios
from wallmo.robot.plant import MAX_SUBSTEPS, Plant, substeps
from wallmo.operation.scenarios import LIFT_Q0
from wallmo.simulation import simulate_scenario
from wallmo.system.studies.cases import varying_steps


@pytest.mark.parametrize("h, h_int, n", [
    (0.25e-3, 1e-3, 1), (0.75e-3, 1e-3, 1), (1e-3, 1e-3, 1), (1.5e-3, 1e-3, 2),
    (2e-3, 1e-3, 2), (0.02, 1e-3, 20), (0.003, 1e-3, 3), (1e-3 + 1e-6, 1e-3, 2),
])
def test_substeps_is_ceil_of_h_over_h_int_and_one_for_a_short_step(h, h_int, n):
    assert substeps(h, h_int) == n


def test_a_step_that_is_a_multiple_of_h_int_up_to_rounding_takes_that_many_substeps():
    # fmpy's steps are differences of communication points: off by an ulp or so
    for k in (1, 2, 3, 7, 20):
        for h in (math.nextafter(k * 1e-3, 0.0), k * 1e-3, math.nextafter(k * 1e-3, 1.0)):
            assert substeps(h, 1e-3) == k


@pytest.mark.parametrize("h, text", [
    (0.0, "step h = 0.0 s must be a finite step > 0 s"),
    (-1e-3, "step h = -0.001 s must be a finite step > 0 s"),
    (math.nan, "step h = nan s must be a finite step > 0 s"),
    (math.inf, "step h = inf s must be a finite step > 0 s"),
    (1e3, f"needs 1e+06 RK4 substeps of at most h_int = 0.001 s; the plant takes at most "
          f"MAX_SUBSTEPS = {MAX_SUBSTEPS} per step (h <= 100 s)"),
    (1e308, "needs inf RK4 substeps"),
])
def test_substeps_refuses_only_what_cannot_work_and_names_the_limit(h, text):
    with pytest.raises(ValueError) as e:
        substeps(h, 1e-3)
    assert text in str(e.value)


def test_a_refused_step_leaves_the_plant_as_it_was():
    plant = Plant(LIFT_Q0)
    plant.step((0.1, 0.0, 0.0), 1e-3)
    before = plant.get_state()
    with pytest.raises(ValueError, match="MAX_SUBSTEPS"):
        plant.step((0.2, 0.0, 0.0), 1e3)
    assert plant.get_state() == before


def test_a_step_shorter_than_h_int_is_one_substep_of_its_own_length():
    """With h_int = 1 ms a 0.5 ms step is bit for bit the step of a plant with h_int = 0.5 ms."""
    coarse, fine = Plant(LIFT_Q0, h_int=1e-3), Plant(LIFT_Q0, h_int=0.5e-3)
    for k in range(200):
        ref = (0.3 * math.sin(k / 20), 0.1, -0.2 * math.cos(k / 30))
        coarse.step(ref, 0.5e-3)
        fine.step(ref, 0.5e-3)
    assert coarse.get_state() == fine.get_state()


def test_rows_with_a_reference_are_counted_by_row_so_that_steps_may_vary():
    """The controller's first reference comes at the second communication point: row 2 of a
    result from t = 0 (the core's), row 1 of one from the first point (fmpy's, aligned)."""
    import numpy as np

    from wallmo.analysis import valid_rows
    from wallmo.simulation import DTYPE

    for times, first in (([0.0, 1.7e-3, 2.2e-3, 3.4e-3], 2), ([1.7e-3, 2.2e-3, 3.4e-3], 1),
                         ([0.0, 1e-3, 2e-3, 3e-3], 2), ([1e-3, 2e-3, 3e-3], 1)):
        r = np.zeros(len(times), DTYPE)
        r["time"] = times
        assert valid_rows(r).tolist() == [k >= first for k in range(len(times))]


def test_the_core_simulation_takes_a_step_sequence():
    """simulate_scenario(steps=...): equal steps give the fixed-step run (the joints bit for bit,
    the times up to the round-off of their sum); a varying sequence ends at the steps' sum, with
    a row per step."""
    sc = scenarios.get("lift")
    fixed = simulate_scenario(sc, "paper")
    listed = simulate_scenario(sc, "paper", steps=[sc.step] * round(sc.stop_time / sc.step))
    for f in ("q1", "q2", "q3", "qd1", "qd2", "qd3", "s", "lead"):
        assert np.array_equal(fixed[f], listed[f]), f
    assert np.abs(fixed["time"] - listed["time"]).max() < 1e-15
    steps = varying_steps(17, sc.stop_time)
    varied = simulate_scenario(sc, "nominal", steps=steps)
    assert len(varied) == len(steps) + 1 and varied["time"][-1] == pytest.approx(steps.sum(), abs=1e-15)
    assert np.all((np.diff(varied["time"]) >= 0.25e-3 - 1e-15) & (np.diff(varied["time"]) <= 2e-3 + 1e-15))
