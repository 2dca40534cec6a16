"""Velocity-PID drives: the exact active-set solve, anti-windup, accuracy and stability of RK4."""
import itertools
import math

import numpy as np
import pytest

from wallmo.robot import arrays, dynamics
from wallmo.robot.arrays import rk4_stability_limit
from wallmo.robot.drives import solve_drives
from wallmo.robot.params import DEFAULT, H_INT_MAX
from wallmo.robot.plant import Plant
from wallmo.operation.scenarios import LIFT_Q0, get
from wallmo.simulation import simulate_scenario

from .test_kinematics import random_joints


def test_active_set_solution_is_consistent_and_unique():
    """tau = clip(u - D qdd) and M qdd + b = tau hold, whatever the starting guess."""
    rng = np.random.default_rng(20)
    p = DEFAULT
    for q in random_joints(300, seed=20):
        qd = rng.normal(size=3)
        u = rng.normal(scale=2000, size=3)
        mt = dynamics.mass_matrix_terms(q[1], math.sin(q[2]), math.cos(q[2]), p)
        bias = dynamics.bias_terms(q, qd, p)
        sols = [solve_drives(mt, bias, u, p.pid_d, p.tau_max, guess)
                for guess in itertools.product((0, 1, -1), repeat=3)]
        qdd, tau, signs = sols[0]
        for other in sols[1:]:
            assert np.allclose(other[0], qdd, rtol=1e-12, atol=1e-9)
        m = arrays.mass_matrix(q, p)
        assert np.allclose(m @ qdd + bias, tau, atol=1e-8)
        expected = np.clip(u - np.array(p.pid_d) * qdd, -np.array(p.tau_max), p.tau_max)
        assert np.allclose(tau, expected, atol=1e-8)
        assert all((s != 0) == (abs(t) >= tm - 1e-9) for s, t, tm in zip(signs, tau, p.tau_max))


def test_zero_reference_holds_the_start_pose_exactly():
    plant = Plant(LIFT_Q0)
    for _ in range(500):
        plant.step((0.0, 0.0, 0.0), 1e-3)
    assert np.max(np.abs(np.array(plant.q) - LIFT_Q0)) < 1e-12
    assert not any(plant.sat)


def test_speed_step_is_tracked():
    plant = Plant(LIFT_Q0)
    ref = (0.1, 0.05, -0.1)
    for _ in range(200):
        plant.step(ref, 1e-3)
    assert np.allclose(plant.qd, ref, atol=1e-4)


def test_integrator_does_not_wind_up_while_saturated():
    """Ask q2 for 3 m/s (unreachable), then for 0: the integrator is frozen while saturated,
    so the speed overshoots the new reference by under 10 % of the speed reached and settles."""
    plant = Plant(LIFT_Q0)
    z_before = None
    for k in range(60):
        plant.step((0.0, 3.0, 0.0), 1e-3)
        if k == 5:
            assert plant.sat[1] == 1
            z_before = plant.get_state()[8]
    z_after = plant.get_state()[8]
    assert plant.sat[1] == 1
    # conditional integration: integrator frozen while the error pushes into the limit
    assert z_after == z_before
    peak = plant.qd[1]
    undershoot = 0.0
    for _ in range(300):
        plant.step((0.0, 0.0, 0.0), 1e-3)
        undershoot = min(undershoot, plant.qd[1])
    assert -undershoot < 0.1 * peak
    assert abs(plant.qd[1]) < 1e-4 and not any(plant.sat)


def test_end_stop_clamps_flags_and_releases():
    q0 = (LIFT_Q0[0], DEFAULT.q_max[1] - 0.01, LIFT_Q0[2])
    plant = Plant(q0)
    hit = False
    for _ in range(300):
        plant.step((0.0, 0.5, 0.0), 1e-3)
        assert plant.q[1] <= DEFAULT.q_max[1]
        hit |= plant.stop[1]
    assert hit and plant.stop[1] and plant.q[1] == DEFAULT.q_max[1] and plant.qd[1] == 0.0
    for _ in range(100):
        plant.step((0.0, -0.1, 0.0), 1e-3)
    assert not plant.stop[1] and plant.q[1] < DEFAULT.q_max[1] - 0.005


def test_state_round_trip_is_bit_identical():
    plant = Plant(LIFT_Q0)
    for _ in range(20):
        plant.step((0.2, 0.4, -0.2), 1e-3)
    plant.step((0.3, 0.6, -0.3), 1e-3)    # a reference step: the D feedforward is active
    state = plant.get_state()
    outputs = (plant.q, plant.qd, plant.tau, plant.sat, plant.stop, plant.pose)
    first = []
    for _ in range(50):
        plant.step((0.5, 1.5, -0.5), 1e-3)
        first.append(plant.q + plant.tau)
    plant.set_state(state)
    assert (plant.q, plant.qd, plant.tau, plant.sat, plant.stop, plant.pose) == outputs
    again = []
    for _ in range(50):
        plant.step((0.5, 1.5, -0.5), 1e-3)
        again.append(plant.q + plant.tau)
    assert first == again


def _max_diffs(a, b):
    dq = max(float(np.max(np.abs(a[f] - b[f]))) for f in ("q1", "q2", "q3"))
    dtau = max(float(np.max(np.abs(a[f] - b[f]))) / DEFAULT.tau_max[i]
               for i, f in enumerate(("tau1", "tau2", "tau3")))
    return dq, dtau


def test_internal_step_accuracy_against_1e5_reference_unsaturated_lift():
    sc = get("lift", s_max=1.5)
    coarse = simulate_scenario(sc, "nominal")
    fine = simulate_scenario(sc.with_changes(h_int=1e-5), "nominal")
    assert not any(coarse[f].any() for f in ("sat1", "sat2", "sat3"))
    dq, dtau = _max_diffs(coarse, fine)
    assert dq <= 1e-6
    assert dtau <= 0.01


def test_internal_step_accuracy_saturated_lift_is_reported():
    """Saturation switching makes the 1 ms step less accurate; measured bound, not a spec.

    From about 0.19 s the joint-limit guard brakes the path (at 3 m/s the arm must stop
    before q2's limit), and the saturated drives switch sign: at those single instants the
    sampled efforts differ by up to about 25 % of a limit, while the joints still agree.
    """
    sc = get("lift", s_max=3.0)
    coarse = simulate_scenario(sc, "paper")
    fine = simulate_scenario(sc.with_changes(h_int=1e-5), "paper")
    dq, dtau_all = _max_diffs(coarse, fine)
    before = coarse["time"] <= 0.18
    _, dtau = _max_diffs(coarse[before], fine[before])
    print(f"saturated lift, h_int 1 ms vs 1e-5 s: max joint error {dq:.3g}, torque {dtau:.3%} of limit "
          f"before the guard brakes, {dtau_all:.3%} with it")
    assert dq < 1e-4 and dtau < 0.05


@pytest.mark.parametrize("payload", [40.0, 90.0, 130.0])
def test_rk4_is_linearly_stable_beyond_the_accepted_internal_step(payload):
    """Over poses the drives can hold, RK4's stability limit exceeds H_INT_MAX."""
    limits = []
    for q in itertools.product(np.linspace(DEFAULT.q_min[0], DEFAULT.q_max[0], 5),
                               np.linspace(DEFAULT.q_min[1], DEFAULT.q_max[1], 3),
                               np.linspace(DEFAULT.q_min[2], DEFAULT.q_max[2], 5)):
        plant = Plant(q, payload=payload)
        if not any(plant.sat):
            limits.append(rk4_stability_limit(plant))
    assert limits and min(limits) > H_INT_MAX


def test_plant_at_h_int_max_is_stable_and_close():
    sc = get("lift", s_max=1.5)
    ref = simulate_scenario(sc, "nominal")
    big = simulate_scenario(sc.with_changes(step=H_INT_MAX, h_int=H_INT_MAX, stop_time=0.25), "nominal")
    t = ref["time"]
    assert np.max(np.abs(np.interp(t, big["time"], big["y"]) - ref["y"])) < 5e-3


def test_bad_plant_arguments_are_rejected():
    with pytest.raises(ValueError, match="payload"):
        Plant(LIFT_Q0, payload=0.0)
    with pytest.raises(ValueError, match="h_int"):
        Plant(LIFT_Q0, h_int=-1e-3)
    with pytest.raises(ValueError, match="h_int"):
        Plant(LIFT_Q0, h_int=1.0)
    with pytest.raises(ValueError, match="q2 = 0.5"):
        Plant((1.1, 0.5, 0.4))
    with pytest.raises(ValueError, match="step"):
        Plant(LIFT_Q0).step((0, 0, 0), 0.0)
