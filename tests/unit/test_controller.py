"""Controller: nominal reference generation, operational-space law, the paper's eqs. 6-10."""
import math

import numpy as np
import pytest

from wallmo.operation import scenarios
from wallmo.control import strategies
from wallmo.control.controller import STRATEGY_IDS, Controller, Inputs, strategy_name
from wallmo.robot.kinematics import forward, solve_jacobian
from wallmo.robot.plant import Plant
from wallmo.operation.scenarios import LIFT_Q0
from wallmo.simulation import simulate, simulate_scenario

ZERO = (0.0, 0.0, 0.0)
NOSAT = (False, False, False)


def stepped(ctrl, mode, alpha, q=LIFT_Q0, qd=ZERO, tau=ZERO, sat=NOSAT, n=1, h=1e-3):
    for _ in range(n):
        ctrl.step(0.0, h, Inputs(mode, alpha, 1.0, q, qd, tau, sat))
    return ctrl


def test_first_step_and_invalid_states_hold():
    ctrl = Controller("nominal", s_max=(1, 1, 1))
    stepped(ctrl, 3, 1.0)            # first step: ignored, whatever the inputs
    assert ctrl.qd_ref == ZERO and not ctrl.started
    stepped(ctrl, 0, 0.0, q=ZERO)    # fmpy's 0.0 inputs: not a plant state
    assert ctrl.qd_ref == ZERO and not ctrl.started
    stepped(ctrl, 3, 0.5)
    assert ctrl.started and ctrl.qd_ref != ZERO


def test_nominal_lift_reference_and_operational_space_law():
    """The law on the state it is given (delay=None: the measured one; tests/unit/test_prediction.py
    checks what the compensated controller predicts)."""
    ctrl = Controller("nominal", s_max=(1.0, 1.0, 2.0), delay=None)
    stepped(ctrl, 3, 0.0)            # first step ignored
    stepped(ctrl, 3, 0.5, n=10)
    xe0 = forward(LIFT_Q0)
    assert ctrl.s == pytest.approx(10 * 1e-3 * 0.5 * 2.0)
    assert ctrl.s_dot == pytest.approx(1.0)
    assert (ctrl.x_ref, ctrl.y_ref, ctrl.theta_ref) == pytest.approx((xe0[0], xe0[1] + ctrl.s, xe0[2]))
    # qd_ref = J^-1 (xd_ref + P (x_ref - K(q))) with the arm still at q0
    v = (0.0 + 0.5 * 0.0, 1.0 + 0.5 * ctrl.s, 0.0)
    assert ctrl.qd_ref == pytest.approx(solve_jacobian(LIFT_Q0, v), rel=1e-12)


def test_mode_change_latches_a_new_start_pose():
    ctrl = Controller("nominal", s_max=(1.0, 1.0, 1.0), delay=None)
    stepped(ctrl, 3, 0.0)
    stepped(ctrl, 3, 1.0, n=5)
    q_new = (1.0, 0.9, 0.6)
    stepped(ctrl, 1, 0.0, q=q_new)
    assert ctrl.s == 0.0 and ctrl.xe0 == forward(q_new)


def test_hold_tracks_the_latched_pose():
    r = simulate("hold", "nominal")
    for f in ("x", "y", "theta"):
        assert np.max(np.abs(r[f] - r[f][0])) < 1e-12


def test_strategy_names_and_ids():
    assert strategy_name(0) == "nominal" and strategy_name("paper") == "paper"
    with pytest.raises(ValueError, match="unknown strategy"):
        strategy_name(7)
    with pytest.raises(ValueError, match="unknown strategy"):
        strategy_name(True)


def test_strategy_table_gives_the_fmu_ids_and_names():
    assert {cls.name: i for i, cls in strategies.STRATEGIES.items()} == STRATEGY_IDS
    assert list(STRATEGY_IDS.items()) == [("nominal", 0), ("paper", 1), ("robust", 2)]
    for i, cls in strategies.STRATEGIES.items():
        assert type(Controller(i).strategy) is cls and type(Controller(cls.name).strategy) is cls


def _closed_loop(ctrl, plant, sc, k0, n):
    """n periods of ``sc``'s stick from period k0 on controller and plant; the outputs per period."""
    out = []
    for k in range(k0, k0 + n):
        mode, alpha, knob = sc.profile.sample(k * sc.step)
        ctrl.step(k * sc.step, sc.step, Inputs(mode, alpha, knob, plant.q, plant.qd, plant.tau,
                                               tuple(bool(v) for v in plant.sat)))
        plant.step(ctrl.qd_ref, sc.step)
        out.append((ctrl.qd_ref, ctrl.s, ctrl.s_dot, ctrl.lead, ctrl.x_ref, plant.get_state()))
    return out


@pytest.mark.parametrize("strategy", sorted(STRATEGY_IDS))
def test_state_round_trip_resumes_bit_identically(strategy):
    """The saturating Lift: state taken after 0.1 s and restored into fresh objects resumes exactly.
    The controller's state is its 17 numbers (the last two: its last step and whether the step has
    varied), the predictor's 25 (wallmo.control.prediction), the payload estimate's 9 (wallmo.control.payload), then the strategy's (robust: the planner's 37, its top speed, the
    3 drives' unexplained efforts, their 3 guard shares and whether those are held)."""
    sc = scenarios.get("lift")
    ctrl, plant = Controller(strategy, s_max=sc.s_max), Plant(sc.q0, payload=sc.payload)
    _closed_loop(ctrl, plant, sc, 0, 100)
    state, plant_state = ctrl.get_state(), plant.get_state()
    assert len(state) == (17 + 25 + 9 + 38 + 7 if strategy == "robust" else 17 + 25 + 9)
    ahead = _closed_loop(ctrl, plant, sc, 100, 50)
    ctrl2, plant2 = Controller(strategy, s_max=sc.s_max), Plant(sc.q0, payload=sc.payload)
    ctrl2.set_state(state)
    plant2.set_state(plant_state)
    assert ctrl2.get_state() == state
    assert _closed_loop(ctrl2, plant2, sc, 100, 50) == ahead


def test_set_state_refuses_a_state_of_another_length():
    state = Controller("robust").get_state()
    with pytest.raises(ValueError, match="too short"):
        Controller("robust").set_state(state[:-1])
    with pytest.raises(ValueError, match="too long"):
        Controller("nominal").set_state(state)


def test_paper_leader_is_the_slowest_saturated_joint_and_mirrors_for_negative_alpha():
    """Synthetic measurement: q1 saturated and moving slower along the path than the stick."""
    for alpha in (1.0, -1.0):
        # a stick slow enough that the joint-limit guard never brakes (lowering from LIFT_Q0,
        # q2 is 0.1 m from its margin: at 1 m/s the guard would lead instead)
        stick = 0.2
        # the law on the measured state (delay=None), which the test makes up
        ctrl = Controller("paper", s_max=(stick, stick, stick), delay=None)
        stepped(ctrl, 3, 0.0)
        stepped(ctrl, 3, 0.0)          # latch x_e0 at LIFT_Q0
        # joint 1 moving at 10 % of the stick's demand along the path, in the stick's direction
        rates = solve_jacobian(LIFT_Q0, (0.0, 1.0, 0.0))
        qd = tuple(0.1 * stick * alpha * r for r in rates)
        stepped(ctrl, 3, alpha, qd=qd, sat=(True, False, False))
        assert ctrl.lead == 1
        assert ctrl.s_dot == pytest.approx(0.1 * stick * alpha, rel=1e-9)
        # the leader is asked for the stick's speed, which it cannot reach
        assert abs(ctrl.qd_ref[0]) > 5 * abs(qd[0])
        # a saturated joint moving faster than the stick does not lead
        stepped(ctrl, 3, alpha, qd=tuple(3 * stick * alpha * r for r in rates), sat=(True, False, False))
        assert ctrl.lead == 0


def test_unsaturated_lift_nominal_and_paper_agree_and_track():
    nom = simulate("lift", "nominal", s_max=1.5)
    pap = simulate("lift", "paper", s_max=1.5)
    assert not any(nom[f].any() for f in ("sat1", "sat2", "sat3"))
    for f in ("q1", "q2", "q3", "x", "y", "theta", "s"):
        assert np.max(np.abs(nom[f] - pap[f])) <= 1e-9
    assert np.max(np.abs(nom["x"] - nom["x"][0])) <= 0.5e-3


def test_saturating_lift_nominal_leaves_the_path_fig9():
    nom = simulate("lift", "nominal")
    assert nom["sat1"].any()
    assert np.max(np.abs(nom["x"] - nom["x"][0])) >= 10e-3


def lift_figures(r, distance=0.3):
    ex = float(np.max(np.abs(r["x"] - r["x"][0])))
    eth = float(np.max(np.abs(r["theta"] - r["theta"][0])))
    reached = np.nonzero(r["y"] >= r["y"][0] + distance)[0]
    t_reach = float(r["time"][reached[0]]) if len(reached) else math.inf
    switches = int(np.count_nonzero(np.diff(r["lead"])))
    return ex, eth, t_reach, switches


def test_saturating_lift_paper_strategy_numbers():
    """Measured (see docs/core.md): the paper's law holds x within ~1.9 mm, slower than nominal
    would have been, close to the torque-limited optimum of 0.2318 s."""
    pap = lift_figures(simulate("lift", "paper"))
    nom = lift_figures(simulate("lift", "nominal"))
    ex, eth, t_reach, switches = pap
    print(f"paper lift 3 m/s: max|x-x0| {ex * 1e3:.3f} mm, max|theta-theta0| {eth * 1e3:.3f} mrad, "
          f"t(y0+0.3 m) {t_reach:.4f} s = {t_reach / 0.2318:.3f} x 0.2318 s, {switches} leader switches")
    assert ex < nom[0] / 10
    assert 0.2318 <= t_reach < 1.05 * 0.2318


@pytest.mark.parametrize("strategy", sorted(STRATEGY_IDS))
def test_only_the_paper_law_warns_once_when_the_step_varies(strategy):
    """The paper's law is made for a fixed communication step (docs/results.md, "Varying
    communication step"): its controller warns at the first step whose length differs from the
    one before, and only then; a master's round-off in the step is no change; the others never
    warn.  The warning changes nothing the controller computes."""
    ctrl = Controller(strategy, s_max=(1, 1, 1))
    warnings = []
    for h in [1e-3] * 5 + [1e-3 * (1 + 1e-12)] * 2 + [0.5e-3, 2e-3, 1e-3]:
        ctrl.step(0.0, h, Inputs(3, 1.0, 1.0, LIFT_Q0, ZERO, ZERO, (True, False, False)))
        warnings.append(ctrl.warning)
    if strategy == "paper":
        assert [i for i, w in enumerate(warnings) if w] == [7]
        assert warnings[7] == ("the paper strategy is made for a fixed communication step, and it changed "
                               "from 0.001 s to 0.0005 s at t = 0 s: under a varying step its lead chatters "
                               "between the joints and the panel can go the wrong way (docs/results.md, "
                               "\"Varying communication step\")")
    else:
        assert warnings == [None] * len(warnings)
    # a controller restored from the state after the warning does not warn again
    again = Controller(strategy, s_max=(1, 1, 1))
    again.set_state(ctrl.get_state())
    again.step(0.0, 0.25e-3, Inputs(3, 1.0, 1.0, LIFT_Q0, ZERO, ZERO, NOSAT))
    assert again.warning is None


def test_watching_the_step_changes_no_result():
    """A varying step gives the same rows whether or not the controller watches the step (the
    watch only reads h), so the paper's law under a varying step is the law as it was."""
    sc = scenarios.get("lift")
    steps = [1e-3, 0.5e-3, 1.5e-3] * 20
    watched = simulate_scenario(sc, "paper", steps=steps)
    original = Controller._watch_step
    try:
        Controller._watch_step = lambda self, t, h: None
        unwatched = simulate_scenario(sc, "paper", steps=steps)
    finally:
        Controller._watch_step = original
    for f in watched.dtype.names:
        assert np.array_equal(watched[f], unwatched[f]), f
