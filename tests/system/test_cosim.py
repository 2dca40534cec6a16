"""The SSP under fmpy's master against the reference simulation, and the paper's figures."""
import numpy as np
import pytest

import wallmo
import wallmo.robot.kinematics
from wallmo.operation import scenarios
from wallmo.analysis import path_error
from wallmo.system.masters.run import run_fmpy

COMPARED = ("q1", "q2", "q3", "x", "y", "theta")


def max_diff(cosim, ref):
    """Largest difference on COMPARED; fmpy's aligned result starts at t = h (ref row 1)."""
    assert np.allclose(cosim["time"], ref["time"][1:], rtol=0, atol=1e-12)
    return max(float(np.max(np.abs(cosim[f] - ref[f][1:]))) for f in COMPARED)


@pytest.mark.parametrize("scenario, strategy, params", [
    ("lift", "nominal", {}),
    ("lift", "paper", {}),
    ("lift", "paper", {"payload": 130.0}),
    ("slide", "paper", {}),
    ("move", "nominal", {}),
    ("install", "nominal", {}),
])
def test_ssp_equals_reference_simulation(built, scenario, strategy, params):
    run = run_fmpy(built["ssp"], scenario, strategy, **params)
    ref = wallmo.simulate(scenario, strategy, **params)
    assert max_diff(run.data, ref) <= 1e-6
    # every recorded signal, not only the pose
    for f in ("qd1", "tau2", "s", "s_dot", "x_ref", "lead", "sat1", "mode", "alpha"):
        assert np.allclose(run.data[f], ref[f][1:], rtol=0, atol=1e-6), f


def test_lift_in_the_ssp_unsaturated_stays_on_the_path(built):
    run = run_fmpy(built["ssp"], "lift", "nominal", s_max=1.5)
    assert not any(run.data[f"sat{i}"].any() for i in (1, 2, 3))
    assert np.max(np.abs(run.data["x"] - run.data["x"][0])) <= 0.5e-3
    assert run.summary["max_path_error_mm"] <= 0.5


def test_lift_in_the_ssp_nominal_leaves_the_path_fig9(built):
    run = run_fmpy(built["ssp"], "lift", "nominal")
    x0 = wallmo.robot.kinematics.forward(scenarios.get("lift").q0)[0]
    assert np.max(np.abs(run.data["x"] - x0)) >= 10e-3


def test_lift_in_the_ssp_paper_numbers_equal_the_reference(built):
    run = run_fmpy(built["ssp"], "lift", "paper")
    ref = wallmo.simulate("lift", "paper")
    pos, ang = path_error(ref)
    assert run.summary["max_path_error_mm"] == pytest.approx(np.nanmax(pos) * 1e3, rel=1e-9)
    assert run.summary["max_angle_error_mrad"] == pytest.approx(np.nanmax(ang) * 1e3, rel=1e-9)
    assert run.summary["leader_switches"] == int(np.count_nonzero(np.diff(ref["lead"])))


def test_install_reaches_the_rails(built):
    run = run_fmpy(built["ssp"], "install", "nominal")
    sc = scenarios.get("install")
    end = run.data[-1]
    assert abs(end["theta"]) <= 1e-3
    assert np.hypot(end["x"] - sc.targets["rail_x"], end["y"] - sc.targets["seat_y"]) <= 1.5e-3
    assert not any(run.data[f"stop{i}"].any() for i in (1, 2, 3))
    assert not any(run.data[f"sat{i}"].any() for i in (1, 2, 3))
    assert run.summary["targets_hit"]


def test_custom_profile_runs_through_an_embedded_joystick(built):
    """A changed stick profile cannot be set under fmpy (String parameter): it is embedded."""
    run = run_fmpy(built["ssp"], "lift", "nominal", alpha=-0.5, stop_time=0.1)
    ref = wallmo.simulate("lift", "nominal", alpha=-0.5, stop_time=0.1)
    assert max_diff(run.data, ref) <= 1e-6
    assert run.data["alpha"].min() == pytest.approx(-0.25)   # 0.1 s into a 0.2 s ramp to -0.5
    assert run.data["s"].min() < 0
