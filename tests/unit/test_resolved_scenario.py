"""A scenario resolved once for a run (wallmo.system.masters.resolved_scenario): what the FMUs get, and
whether the joystick plays its built-in stick."""
from __future__ import annotations

import dataclasses

import pytest

from wallmo.operation import scenarios
from wallmo.system.masters.resolved_scenario import resolve
from wallmo.system.ssp.format import scenario_values


@pytest.mark.parametrize("name", list(scenarios.BUILDERS))
def test_a_bare_run_sets_what_the_ssp_holds_for_the_scenario(name):
    """Without parameters a run gives the FMUs the scenario's parameter set, and the strategy."""
    run = resolve(name, "robust", {})
    assert run.values == {**scenario_values(name), "controller.strategy": 2}
    assert run.scenario == scenarios.get(name) and run.strategy == "robust"


def test_a_payload_leaves_the_built_in_stick():
    run = resolve("lift", 1, {"payload": 130.0, "step": 0.5e-3})
    assert run.plays_builtin_profile and not run.needs_embedded_profile
    assert scenarios.SCENARIO_IDS[run.values["joystick.scenario"]] == "lift"
    assert run.values["plant.payload"] == run.scenario.payload == 130.0
    assert run.values["controller.strategy"] == 1 and run.strategy == "paper"


def test_a_change_of_the_stick_needs_an_embedded_profile():
    run = resolve("lift", "nominal", {"alpha": 0.5})
    assert not run.plays_builtin_profile and run.needs_embedded_profile
    assert "joystick.scenario" not in run.values       # the copy's default, 0, plays the embedded one


def test_hold_has_no_built_in_stick():
    run = resolve("hold", "nominal", {})
    assert not run.plays_builtin_profile and run.needs_embedded_profile
    assert "joystick.scenario" not in run.values


def test_the_operator_plays_no_profile():
    run = resolve("operator", "nominal", {"reaction_delay": 0.2})
    assert not run.plays_builtin_profile and not run.needs_embedded_profile
    assert scenarios.SCENARIO_IDS[run.values["joystick.scenario"]] == "operator"
    assert run.values["joystick.reaction_delay"] == 0.2


@pytest.mark.parametrize("name", ["lift", "operator"])
def test_a_profile_replaces_the_stick(tmp_path, name):
    csv = tmp_path / "stick.csv"
    csv.write_text("time,mode,alpha,knob\n0,3,0,1\n0.1,3,0.5,1\n0.2,3,0,1\n")
    run = resolve(name, "nominal", {"profile": str(csv)})
    assert run.profile_file == str(csv) and run.scenario.operator is None
    assert run.scenario.profile.alpha == (0.0, 0.5, 0.0)
    assert not run.plays_builtin_profile and run.needs_embedded_profile
    assert run.values["joystick.scenario"] == 0


def test_without_a_parameter_is_the_run_resolved_without_it():
    run = resolve("lift", "paper", {"payload": 100.0, "alpha": 0.5})
    less = run.without("alpha")
    assert less == resolve("lift", "paper", {"payload": 100.0})
    assert less.plays_builtin_profile and not run.plays_builtin_profile


@pytest.mark.parametrize("name, strategy, params, text", [
    ("nope", "nominal", {}, "unknown scenario 'nope'"),
    ("lift", "fastest", {}, "unknown strategy 'fastest'"),
    ("lift", "nominal", {"payload": "x"}, "payload = 'x' is not allowed"),
    ("lift", "nominal", {"speed": 3}, "no parameter.*speed"),
])
def test_what_a_scenario_refuses_is_a_value_error(name, strategy, params, text):
    with pytest.raises(ValueError, match=text):
        resolve(name, strategy, params)


def test_it_is_made_once_and_stays_as_made():
    run = resolve("lift", "nominal", {})
    with pytest.raises(dataclasses.FrozenInstanceError):
        run.scenario = scenarios.get("slide")
