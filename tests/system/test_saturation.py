"""The saturation study's goals (wallmo.system.studies.study) on the SSP under fmpy's master at 1 ms.

Every case runs the co-simulation; the nominal and robust strategies for all
24 cases are in the default suite, the paper's law and the full report
(``wallmo study``) are long tests.
"""
from __future__ import annotations

import numpy as np
import pytest

from wallmo import simulation
from wallmo.system.studies import cases as study_cases
from wallmo.robot.drives import HELD, SETPOINT_MODES, InterpolatedSetpoint
from wallmo.robot.params import DEFAULT
from wallmo.system.studies import study as system_study
from wallmo.system.masters.run import run_fmpy

CASES = study_cases.cases()
IDS = [f"{c.name}-{c.payload:g}kg" for c in CASES]


@pytest.fixture(scope="module")
def bounds():
    return system_study.time_optimal_bounds(study_cases.PAYLOADS)


@pytest.fixture(scope="module")
def runs(built, bounds):
    """Lazily run and cache (case, strategy) on the SSP."""
    cache = {}

    def get(case, strategy, setpoint_mode=HELD):
        key = (case, strategy, setpoint_mode)
        if key not in cache:
            cache[key] = run_fmpy(built["ssp"], case.primitive, strategy, **case.params(
                bounds[case.payload]["free"], setpoint_mode=setpoint_mode)).data
        return cache[key]
    return get


def row(runs, bounds, case, strategy="robust", setpoint_mode=HELD):
    return system_study.evaluate(case, runs(case, strategy, setpoint_mode), bounds[case.payload])


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_nominal_saturates_a_drive_in_every_case(runs, case):
    """The study's premise: every case is one where the nominal controller saturates."""
    data = runs(case, "nominal")
    assert any(np.any(data[f"sat{i}"]) for i in (1, 2, 3))


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_robust_keeps_the_panel_on_its_path(runs, bounds, case):
    r = row(runs, bounds, case)
    assert r["path_error_mm"] <= system_study.PATH_ERROR_GOAL_MM
    assert r["end_stop_s"] == 0
    assert r["nan_values"] == 0
    assert r["switches_per_s"] <= system_study.SWITCH_GOAL_PER_S


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_robust_keeps_the_panel_on_its_path_with_interpolating_drives(runs, bounds, case):
    """The same goals with the plant's and the controller's setpoint_mode 1 (measured: 0.26 mm
    worst, Slide - at 40 kg; at most 4 switches in a second)."""
    r = row(runs, bounds, case, setpoint_mode=1)
    assert r["path_error_mm"] <= system_study.PATH_ERROR_STRETCH_MM
    assert r["end_stop_s"] == 0
    assert r["nan_values"] == 0
    assert r["switches_per_s"] <= system_study.SWITCH_GOAL_PER_S


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_robust_path_error_stretch_goal(runs, bounds, case):
    assert row(runs, bounds, case)["path_error_mm"] <= system_study.PATH_ERROR_STRETCH_MM


@pytest.mark.parametrize("case", [c for c in CASES if c.primitive == "slide" and c.payload == 90.0],
                         ids=lambda c: c.name)
def test_cosimulation_is_the_reference_simulation(runs, bounds, case):
    """The SSP under fmpy gives what the core's simulation gives (so the robustness grid, run
    on the core, stands for the co-simulation).  Not bit for bit: the joystick FMU samples its
    profile at fmpy's time, a sum of steps, which differs from k h by ~1e-15 s.  That reaches
    the path speed (~1e-14), and the drives' PID gain (5e4) turns speed differences into
    effort differences 5e4 times larger; the delay compensation, which feeds the controller's
    own outputs back into its prediction and learns each drive's lag from measured speeds, carries
    them a little further: efforts agree to 1e-8 of their limits (measured 3.5e-9, 1.4e-6 N.m
    on tau3 in slide+3; 1e-9 before the compensation), everything else to 1e-9 (measured
    2.5e-10 on qd3)."""
    cosim = runs(case, "robust")
    ref = simulation.simulate_scenario(case.scenario(bounds[case.payload]["free"]), "robust")[1:]
    limits = {f"tau{i + 1}": t for i, t in enumerate(DEFAULT.tau_max)}
    for f in cosim.dtype.names:
        atol = 1e-8 * limits[f] if f in limits else 1e-9
        assert np.allclose(cosim[f], ref[f], rtol=0, atol=atol), f
    assert np.array_equal(cosim["lead"], ref["lead"])


#: The Lift-up cases compared with the safe bound, one per payload of study_cases.BOUND_PAYLOADS.
BOUND_CASES = [study_cases.StudyCase("lift", 1, study_cases.BOUND_SPEED, m) for m in study_cases.BOUND_PAYLOADS]
#: What keeps robust's Lift from 1.05 t*_safe, measured on this SSP at 1 ms (t/t*_safe), per
#: (setpoint mode, payload).  At 40 and 60 kg the joint-limit guard brakes for q2's range before
#: 0.3 m (_GUARD); held, the acceleration phase loses time (_HELD_RAMP, the drives' physics).
_GUARD = ("the joint-limit guard: it brakes within the efforts of the payload interval identified at "
          "rest, 0.95 of what joint 1 has left where the arm model explains its effort (48.2 m/s^2 along "
          "this Lift at 40 kg, where the safe optimum brakes at up to 55.7) and caps the demand for a brake the planner builds up over 20 ms, so the speed is capped before "
          "0.3 m (the whole range's 19.9 m/s^2 took 1.250x / 1.156x held, 1.174x / 1.097x interpolated "
          "at 40 / 60 kg; docs/mechanisms.md)")
_HELD_RAMP = ("the held setpoint's in-step effort ramp, a property of the drives: a speed reference held "
              "over the step makes the PID's effort ramp inside it (90 kg: 0.87 to 0.99 of joint 1's "
              "limit) and the planner keeps the end-of-step sample, the ramp's peak, within rho of the "
              "limit, while the bound holds the limit effort all the time: the cruise lost "
              "12-25 ms of the 19-27 ms lost (rho 0.985; 40-130 kg, behind the safe optimum from 15 ms to the first "
              "brake); joint 1 reaches its limit in the cruise, each followed by the back-off of 0.1 of sdd that keeps "
              "the grid's Slides on their path (0.02: 1.042x at 130 kg, 0.65 mm in the grid; "
              "docs/mechanisms.md); with the payload known, an offline planner through the same loop "
              "still takes 1.057-1.121x (wallmo.system.studies.achievable, a local optimum)")
LIFT_TIME_XFAIL = {
    (HELD, 40.0): f"measured 1.121x: {_GUARD}; and {_HELD_RAMP}",
    (HELD, 60.0): f"measured 1.103x: {_GUARD}; and {_HELD_RAMP}",
    (HELD, 90.0): f"measured 1.086x: {_HELD_RAMP}",
    (HELD, 110.0): f"measured 1.074x: {_HELD_RAMP}",
    (HELD, 130.0): f"measured 1.068x: {_HELD_RAMP}",
}


@pytest.fixture(scope="module")
def safe_bounds():
    return system_study.time_optimal_bounds(study_cases.BOUND_PAYLOADS)


class LiftTimeAboveGoal(AssertionError):
    """robust's Lift took more than TIME_GOAL times the safe bound (the one miss a strict xfail
    below may expect: a path error or an end stop in the same case still fails the test)."""


def _lift_time_cases():
    for mode in sorted(SETPOINT_MODES):
        for c in BOUND_CASES:
            reason = LIFT_TIME_XFAIL.get((mode, c.payload))
            marks = [pytest.mark.xfail(strict=True, raises=LiftTimeAboveGoal, reason=reason)] if reason else []
            yield pytest.param(c, mode, marks=marks, id=f"{SETPOINT_MODES[mode].name}-{c.payload:g}kg")


@pytest.mark.parametrize("case, setpoint_mode", list(_lift_time_cases()))
def test_robust_lift_time_within_the_goal_against_the_safe_bound(built, safe_bounds, case, setpoint_mode):
    """t(y0 + 0.3 m) <= TIME_GOAL (1.05) t*_safe at 4.32 m/s under each drive setpoint mode: t*_safe is
    the least time of a motion under the torque limits that can still stop inside the joint-limit
    guard's segment (time_optimal.safe_lift_time_optimal)."""
    b = safe_bounds[case.payload]
    r = system_study.evaluate(case, run_fmpy(built["ssp"], case.primitive, "robust", **case.params(
        b["free"], setpoint_mode=setpoint_mode)).data, b)
    assert r["path_error_mm"] <= system_study.PATH_ERROR_STRETCH_MM and r["end_stop_s"] == 0
    if r["time_ratio_safe"] > system_study.TIME_GOAL:
        raise LiftTimeAboveGoal(f"{r['time_ratio_safe']:.3f}x")


def test_robust_equals_nominal_when_no_drive_saturates(built):
    a = run_fmpy(built["ssp"], "install", "nominal").data
    b = run_fmpy(built["ssp"], "install", "robust").data
    assert not any(np.any(a[f"sat{i}"]) for i in (1, 2, 3))
    for f in a.dtype.names:
        assert np.array_equal(a[f], b[f]), f


@pytest.mark.xfail(strict=True, reason="the joystick commands a speed; a panel kept on its path "
                   "covers less distance than the scripted stick assumes (docs/results.md)")
def test_install_at_full_stick_speed_ends_at_the_rails(built):
    run = run_fmpy(built["ssp"], "install", "robust", s_max=list(system_study.INSTALL_S_MAX),
                   ramp=0.1)
    assert run.summary["max_path_error_mm"] <= 1.5
    assert run.summary["target_miss_mm"] <= 1.5


@pytest.mark.long
@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_paper_law_runs_every_case_without_nan(runs, case):
    data = runs(case, "paper")
    assert not any(np.any(~np.isfinite(data[f])) for f in data.dtype.names
                   if data.dtype[f].kind == "f")


@pytest.mark.long
def test_study_report_is_generated(built, tmp_path):
    written = system_study.run_all(built["ssp"], tmp_path)
    text = (tmp_path / "results.md").read_text()
    assert "## Lift time against the time-optimal bound" in text
    assert all(p.is_file() for p in written)
