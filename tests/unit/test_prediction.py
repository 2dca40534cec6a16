"""Exchange-delay compensation (wallmo.control.prediction) and what it does to the tracking."""
import math

import pytest

from wallmo import analysis
from wallmo.operation import scenarios
from wallmo.control.controller import Controller, Inputs
from wallmo.robot.kinematics import forward
from wallmo.control.prediction import JACOBI_DELAY, MAX_DELAY, Predictor
from wallmo.operation.scenarios import LIFT_Q0
from wallmo.simulation import simulate_scenario
from wallmo.system.studies.cases import STEP_CASES

NOSAT = (False, False, False)
H = 1e-3


def test_delay_is_a_whole_number_of_steps_in_range():
    assert JACOBI_DELAY == 1
    for bad in (-1, MAX_DELAY + 1, 1.0, True):
        with pytest.raises(ValueError, match="delay"):
            Predictor(bad)
    with pytest.raises(ValueError, match="delay"):
        Controller("nominal", delay=MAX_DELAY + 1)


def plant_moves(p: Predictor, asked, n: int, lag=(0.0, 0.0, 0.0)):
    """n steps of a joint state that moves, over each step, at the reference sent ``delay``
    steps before (Jacobi: the one sent the step before) less ``lag``; the last prediction."""
    q, sent = list(LIFT_Q0), []
    for k in range(n):
        held = sent[k - 1 - p.delay] if k - 1 - p.delay >= 0 else (0.0, 0.0, 0.0)
        if k:
            q = [q[i] + H * (held[i] - (lag[i] if any(held) else 0.0)) for i in range(3)]
        pred = p.predict(q, held, NOSAT, H)
        sent.append(p.reference(asked(k)))
    return q, pred, sent


@pytest.mark.parametrize("delay", range(MAX_DELAY + 1))
def test_a_joint_at_a_steady_speed_is_predicted_delay_and_a_half_steps_ahead(delay):
    v = (0.2, -0.1, 0.3)
    p = Predictor(delay)
    q, (q_pred, qd_pred), sent = plant_moves(p, lambda k: v, 20)
    assert sent[-1] == pytest.approx(v, abs=1e-15)       # it follows: no lag
    assert q_pred == pytest.approx([q[i] + (delay + 0.5) * H * v[i] for i in range(3)], abs=1e-14)
    assert qd_pred == pytest.approx(v, abs=1e-15)


def test_a_saturated_joint_is_extrapolated_at_its_measured_speed():
    p = Predictor(1)
    p.reference((5.0, 0.0, 0.0))       # asked for far more than it does
    q_pred, qd_pred = p.predict(LIFT_Q0, (0.1, 0.0, 0.0), (True, False, False), H)
    assert q_pred[0] == pytest.approx(LIFT_Q0[0] + 1.5 * H * 0.1)
    assert qd_pred[0] == 0.1


def test_the_lag_of_a_drive_is_learnt_and_bounded_by_the_change_of_its_reference():
    """A ramp of 0.01 per step that the joint follows 0.002 behind: the lag is learnt and
    added to the reference; a joint that never moves learns at most the change per step."""
    p = Predictor(1)
    plant_moves(p, lambda k: (0.0, 0.01 * k, 0.0), 400, lag=(0.0, 0.002, 0.0))
    assert p.lag[1] == pytest.approx(0.002, rel=1e-3)
    still = Predictor(1)
    for k in range(400):
        still.predict(LIFT_Q0, (0.0, 0.0, 0.0), NOSAT, H)
        still.reference((0.0, 0.01 * k, 0.0))
    assert 0.0 < still.lag[1] <= 0.01 + 1e-12


def test_a_mode_change_latches_the_predicted_pose():
    """After 5 steps asking for Lift, the arm (still measured at q0) is predicted to have
    moved on: the next primitive starts from the predicted pose, not the measured one."""
    ctrl = Controller("nominal", s_max=(1.0, 1.0, 1.0))
    zero = (0.0, 0.0, 0.0)
    for alpha in (0.0,) + (1.0,) * 5:
        ctrl.step(0.0, H, Inputs(3, alpha, 1.0, LIFT_Q0, zero, zero, NOSAT))
    asked = ctrl.predictor.asked
    ctrl.step(0.0, H, Inputs(1, 0.0, 1.0, LIFT_Q0, zero, zero, NOSAT))
    q_pred = [LIFT_Q0[i] + H * asked[i] + 0.5 * H * (0.25 * asked[i] + 0.75 * (2 * asked[i] - asked[3 + i]))
              for i in range(3)]
    assert ctrl.s == 0.0 and ctrl.xe0 == pytest.approx(forward(q_pred), abs=1e-15)
    assert ctrl.xe0 != forward(LIFT_Q0)


#: A Lift up at 3 m/s from a pose where no drive saturates at the samples (docs/results.md's table).
UNSATURATED_CASE = STEP_CASES["unsaturated"]


@pytest.mark.parametrize("strategy", ["nominal", "robust"])
def test_compensation_removes_the_error_proportional_to_the_step(strategy):
    """Measured (docs/results.md has the table): without compensation nominal's path error is
    first order in the step (1.50 mm at 1 ms); with it 0.031 (nominal) and 0.047 mm (robust) at
    1 ms, of order 1.99 and 2.4 from 1 to 2 ms, and below 1 ms at the floor that the drives'
    response to the stick's and the guard's changes of acceleration leaves (about 0.02 mm at any
    step).  Robust without compensation is no longer first order: its planner, which follows a
    bound moving with the path speed at once, lets joint 1 reach its limit at 1 and 2 ms
    (0.70 / 0.42 / 2.74 mm at 0.5 / 1 / 2 ms), so only the compensation's gain is checked."""
    def err(h, delay):
        return analysis.summary(simulate_scenario(scenarios.get("lift", step=h, h_int=1e-3, **UNSATURATED_CASE), strategy,
                                    delay=delay))["max_path_error_mm"]

    before = {h: err(h, None) for h in (0.5e-3, 1e-3)}
    after = {h: err(h, JACOBI_DELAY) for h in (1e-3, 2e-3)}
    if strategy == "nominal":
        assert 1.4 <= before[1e-3] <= 1.6
        assert math.log2(before[1e-3] / before[0.5e-3]) == pytest.approx(1.0, abs=0.2)
    assert after[1e-3] <= min(0.05, before[1e-3] / 5)
    assert math.log2(after[2e-3] / after[1e-3]) >= 1.8
