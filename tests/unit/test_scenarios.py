"""Built-in scenarios and the reference simulation's coupling."""
import numpy as np
import pytest

from wallmo.operation import scenarios
from wallmo.control.controller import Controller, Inputs
from wallmo.robot.plant import Plant
from wallmo.signals import FIELDS
from wallmo.simulation import DTYPE, simulate


def test_result_has_every_field_and_the_initial_row():
    r = simulate("lift", "nominal", stop_time=0.01)
    assert r.dtype == DTYPE and r.dtype.names == FIELDS
    assert len(r) == 11 and r["time"][0] == 0.0 and r["time"][-1] == pytest.approx(0.01)
    assert tuple(r[0][["q1", "q2", "q3"]].tolist()) == scenarios.LIFT_Q0


def test_coupling_is_jacobi_with_zero_inputs_before_the_first_exchange():
    """Row k+1's plant state comes from the reference computed on row k-1's measurements."""
    sc = scenarios.get("lift", stop_time=0.02)
    r = simulate(sc)
    plant = Plant(sc.q0, payload=sc.payload)
    ctrl = Controller("nominal", s_max=sc.s_max)
    zeros = (0.0,) * 3
    ctrl.step(0.0, sc.step, Inputs(0, 0.0, 0.0, zeros, zeros, zeros, (False,) * 3))
    plant.step((0.0, 0.0, 0.0), sc.step)
    for k in range(1, 20):
        ref = ctrl.qd_ref
        mode, alpha, knob = sc.profile.sample(k * sc.step)
        ctrl.step(k * sc.step, sc.step, Inputs(mode, alpha, knob, plant.q, plant.qd, plant.tau,
                                               tuple(bool(v) for v in plant.sat)))
        plant.step(ref, sc.step)
        assert plant.q == tuple(r[k + 1][["q1", "q2", "q3"]].tolist())


@pytest.mark.parametrize("name", ["lift", "slide", "move"])
def test_fast_scenarios_saturate_nominal_and_stay_in_range(name):
    r = simulate(name, "nominal")
    assert any(r[f"sat{i}"].any() for i in (1, 2, 3))
    assert not any(r[f"stop{i}"].any() for i in (1, 2, 3))


def test_install_at_operator_speed_reaches_the_rails_without_saturating():
    sc = scenarios.get("install")
    r = simulate(sc)
    end = r[-1]
    assert not any(r[f"sat{i}"].any() or r[f"stop{i}"].any() for i in (1, 2, 3))
    assert abs(end["theta"]) <= 1e-3
    assert np.hypot(end["x"] - sc.targets["rail_x"], end["y"] - sc.targets["seat_y"]) <= 1.5e-3
    # it went through Move, Slide and Lift, and ended in hold
    assert [m for m in (1, 2, 3, 0) if m in set(r["mode"].tolist())] == [1, 2, 3, 0]


def test_unknown_scenario_and_parameter():
    with pytest.raises(ValueError, match="unknown scenario 'nope'"):
        scenarios.get("nope")
    with pytest.raises(ValueError, match="no parameter.*speed"):
        scenarios.get("lift", speed=3)


def test_payload_changes_the_plant_not_the_controller():
    light = simulate("lift", "nominal", payload=40.0, stop_time=0.05)
    heavy = simulate("lift", "nominal", payload=130.0, stop_time=0.05)
    assert not np.array_equal(light["q2"], heavy["q2"])
