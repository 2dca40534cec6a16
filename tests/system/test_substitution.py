"""Component substitution: a user's FMU in the place of the plant, controller or joystick, checked
against the component's interface first, under fmpy and libcosim (FMUs made by tests/candidates.py)."""
from __future__ import annotations

import json
import re
import subprocess
import sys

import numpy as np
import pytest

import wallmo
from wallmo.system.masters.run import read_csv

MASTERS = ["fmpy", "libcosim"]


def wallmo_cli(*args):
    return subprocess.run([sys.executable, "-m", "wallmo", *map(str, args)], capture_output=True, text=True,
                          timeout=600)


@pytest.mark.parametrize("master", MASTERS)
def test_renamed_copy_fits_and_gives_identical_results(built, candidates, master):
    fmu = candidates["renamed"]
    assert wallmo.check_fmu("controller", fmu, ssp=built["ssp"], scenario="lift") == []
    ours = wallmo.run("lift", "robust", master, ssp=built["ssp"], payload=130.0)
    theirs = wallmo.run("lift", "robust", master, ssp=built["ssp"], payload=130.0, fmus={"controller": fmu})
    for f in ours.data.dtype.names:
        assert np.array_equal(ours.data[f], theirs.data[f]), f
    assert theirs.provenance["components"]["controller"]["file"] == str(fmu)
    assert theirs.strategy == "MyController-robust" and theirs.provenance["strategies"] == ["MyController-robust"]
    assert "components" not in ours.provenance


@pytest.mark.parametrize("name, component, line", [
    ("missing_input", "controller", "NoQ2.fmu: connector controller.q2: no such input in NoQ2.fmu"),
    ("wrong_unit", "controller", "RadQ2.fmu: connector controller.q2: SSD says unit m, FMU says rad"),
    ("missing_parameter", "plant", "NoPayload.fmu: parameter payload: component plant (NoPayload.fmu) "
                                   "has no variable 'payload'"),
], ids=["missing-input", "wrong-unit", "missing-parameter"])
def test_a_misfit_is_refused_before_running_one_line_per_mismatch(built, candidates, tmp_path, name, component,
                                                                  line):
    fmu = candidates[name]
    problems = wallmo.check_fmu(component, fmu, ssp=built["ssp"])
    assert problems == [f"{fmu.parent}/{line}"]
    with pytest.raises(wallmo.RunError, match="^" + re.escape(problems[0]) + "$"):
        wallmo.run("install", ssp=built["ssp"], fmus={component: fmu})
    p = wallmo_cli("run", "install", "--ssp", built["ssp"], "--fmu", f"{component}={fmu}", "--out", tmp_path)
    assert p.returncode == 1 and p.stderr == f"wallmo: error: {problems[0]}\n"
    assert not (tmp_path / "results.csv").exists()
    p = wallmo_cli("check", built["ssp"], "--fmu", f"{component}={fmu}")
    assert p.returncode == 1
    assert p.stdout.splitlines() == [f"{built['ssp']}: 0 problem(s)", problems[0],
                                     f"{fmu}: 1 problem(s) as the {component} in scenario install"]


def test_bad_fmu_options_are_one_line(built, candidates, tmp_path):
    for args, text in [(["--fmu", "arm=x.fmu"], "no component 'arm' to substitute"),
                       (["--fmu", "controller"], "expected COMPONENT=FILE"),
                       (["--fmu", f"controller={tmp_path / 'none.fmu'}"], "none.fmu: no such FMU file"),
                       (["--fmu", f"controller={candidates['renamed']}", "--fmu", f"controller={candidates['plain']}"],
                        "the controller is already given")]:
        p = wallmo_cli("run", "lift", "--ssp", built["ssp"], "--out", tmp_path, *args)
        assert p.returncode == 1 and p.stderr.count("\n") == 1 and text in p.stderr, (args, p.stderr)


@pytest.mark.parametrize("master", MASTERS)
def test_fmi2error_mid_run_is_one_line_and_keeps_the_steps_done(built, candidates, master):
    with pytest.raises(wallmo.RunFailed) as e:
        wallmo.run("lift", "robust", master, ssp=built["ssp"], fmus={"joystick": candidates["failing"]})
    msg = str(e.value)
    assert msg == "joystick: stick lost at t = 0.1 s; stopped at t = 0.1 s, after 100 of 250 steps"
    assert e.value.detail == {"fmpy": "fmi2DoStep failed with status 3 (error)",
                              "libcosim": "libcosim: Simulation error: joystick: Model error: stick lost at t = 0.1 s"
                              }[master]
    r = e.value.result
    assert not r.ok and r.error == msg
    assert len(r.data) == 100 and r.data["time"][-1] == pytest.approx(0.1)
    assert np.all(r.data["mode"] == 3) and r.data["alpha"][-1] == pytest.approx(0.5)
    assert np.all(np.isfinite(r.data["q2"])) and r.data["y"][-1] > r.data["y"][0]     # it was lifting


def test_a_joystick_without_our_scenario_parameter_plays_its_own_stick(built, candidates, tmp_path):
    """No profile is embedded in it (that needs our 'scenario' parameter): the scenario gives start
    pose, payload and speeds, the candidate the stick; here until it fails at 0.1 s."""
    fmu = candidates["own_stick"]
    assert wallmo.check_fmu("joystick", fmu, ssp=built["ssp"], scenario="lift", payload=130.0) == []
    with pytest.raises(wallmo.RunFailed, match="stick lost.*after 100 of 250 steps$") as e:
        wallmo.run("lift", ssp=built["ssp"], payload=130.0, fmus={"joystick": fmu})
    assert e.value.result.data["alpha"][-1] == pytest.approx(0.5)
    profile = tmp_path / "p.csv"
    profile.write_text("time,mode,alpha,knob\n0,3,0,1\n0.1,3,1,1\n")
    with pytest.raises(wallmo.RunError, match="plays its own stick: it has no 'scenario' parameter"):
        wallmo.run("lift", ssp=built["ssp"], profile=str(profile), fmus={"joystick": fmu})


def test_fmi2error_mid_run_on_the_command_line(built, candidates, tmp_path):
    p = wallmo_cli("run", "lift", "--ssp", built["ssp"], "--fmu", f"joystick={candidates['failing']}",
                   "--out", tmp_path)
    assert p.returncode == 1 and p.stderr.count("\n") == 1
    assert "stick lost" in p.stderr and f"the 100 steps done are in {tmp_path}" in p.stderr
    assert len(read_csv(tmp_path / "results.csv")) == 100
    doc = json.loads((tmp_path / "summary.json").read_text())
    assert "stick lost" in doc["provenance"]["error"]


@pytest.mark.parametrize("master", MASTERS)
def test_a_controller_of_its_own_runs_end_to_end(built, candidates, master):
    fmu = candidates["plain"]
    assert wallmo.check_fmu("controller", fmu, ssp=built["ssp"]) == []
    install = wallmo.run("install", "nominal", master, ssp=built["ssp"], fmus={"controller": fmu})
    ours = wallmo.run("install", "nominal", master, ssp=built["ssp"])
    assert len(install.data) == len(ours.data)
    assert wallmo.nan_values(install) == 0 and wallmo.targets_hit(install, wallmo.targets("install"))
    assert np.max(np.abs(install.data["y"] - ours.data["y"])) < 1e-4     # the same law where nothing saturates
    lift = wallmo.run("lift", "nominal", master, ssp=built["ssp"], payload=130.0, fmus={"controller": fmu})
    assert lift.summary["max_path_error_mm"] > 1.5                        # no guard, no re-derived path
