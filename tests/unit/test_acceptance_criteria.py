"""The acceptance criteria (wallmo.acceptance.criteria) on made-up runs: they read the panel's
measured pose against the scenario's path and stick, never the candidate's reference outputs."""
from __future__ import annotations


import numpy as np
import pytest

from wallmo.operation import scenarios
from wallmo.acceptance.criteria import AtRest, MeasuredRun, OnPath, Reaches, Travels
from wallmo.robot.kinematics import forward
from wallmo.robot.params import DEFAULT
from wallmo.control.primitives import LIFT, MOVE, SLIDE
from wallmo.simulation import DTYPE

XE0 = forward(scenarios.LIFT_Q0, DEFAULT)


@pytest.mark.parametrize("prim, s", [(LIFT, 0.2), (MOVE, -0.1), (SLIDE, 0.3)])
def test_a_pose_on_the_path_is_its_progress_and_no_deviation(prim, s):
    pose = prim.pose(s, XE0, DEFAULT)
    assert prim.progress(pose, XE0, DEFAULT) == pytest.approx(s, abs=1e-12)
    assert prim.deviation(pose, XE0, DEFAULT) == pytest.approx((0.0, 0.0), abs=1e-12)


def test_deviation_is_what_the_path_keeps():
    x, y, th = XE0
    assert LIFT.deviation((x + 2e-3, y + 0.1, th + 3e-3), XE0) == pytest.approx((2e-3, 3e-3))
    assert MOVE.deviation((x + 0.1, y - 2e-3, th), XE0) == pytest.approx((2e-3, 0.0))
    assert SLIDE.deviation((x, y + 2e-3, th), XE0) == pytest.approx((2e-3, 0.0))


def lift_run(y_of_t, stop_time=0.3, x_ref=0.0):
    """A Lift scenario (stick held) and a result whose panel rises as ``y_of_t`` [m] of t [s]."""
    sc = scenarios.get("lift", stop_time=stop_time)
    t = np.arange(1, sc.n_steps + 1) * sc.step
    data = np.zeros(len(t), DTYPE)
    data["time"] = t
    data["x"], data["theta"] = XE0[0], XE0[2]
    data["y"] = XE0[1] + np.array([y_of_t(v) for v in t])
    data["x_ref"] = x_ref
    return MeasuredRun(sc, data)


def test_the_candidates_reference_decides_nothing():
    on, off = lift_run(lambda t: 2.0 * t, x_ref=0.0), lift_run(lambda t: 2.0 * t, x_ref=XE0[0])
    assert OnPath(1.5e-3, 1e-3).failures(on) == OnPath(1.5e-3, 1e-3).failures(off) == []
    assert Reaches(0.3).failures(on) == []


@pytest.mark.parametrize("y, words", [(lambda t: 0.0, "travelled 0 mm"), (lambda t: -t, "the wrong way")])
def test_no_progress_is_named(y, words):
    failures = Reaches(0.3).failures(lift_run(y))
    assert len(failures) == 1 and failures[0].startswith("no progress") and words in failures[0]


def test_where_a_released_stroke_comes_to_rest():
    sc = scenarios.get("move", hold=0.1, ramp=0.05, stop_time=0.6)
    t = np.arange(1, sc.n_steps + 1) * sc.step
    asked = 1.5 * 0.15                                       # s_max * (ramp + hold) [m]
    data = np.zeros(len(t), DTYPE)
    data["time"] = t
    data["y"], data["theta"] = XE0[1], XE0[2]
    for end, fails in ((0.5 * asked, False), (0.05 * asked, True), (2.0 * asked, True)):
        data["x"] = XE0[0] + np.minimum(t / 0.3, 1.0) * end
        run = MeasuredRun(sc, data.copy())
        assert run.stroke.asked[-1] == pytest.approx(asked, rel=1e-9)
        assert bool(Travels(0.1, 1.5).failures(run)) == fails
        assert AtRest(2e-3, 0.1).failures(run) == []
    data["x"] = XE0[0] + 0.01 * t                            # still creeping at 10 mm/s
    assert "not at rest" in AtRest(2e-3, 0.1).failures(MeasuredRun(sc, data))[0]


def test_a_scenario_of_several_primitives_is_no_stroke():
    run = MeasuredRun(scenarios.get("install"), np.zeros(3, DTYPE))
    with pytest.raises(ValueError, match="not one stroke"):
        run.stroke
