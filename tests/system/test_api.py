"""The Python API (wallmo.run, compare, check_fmu and the helpers a test asserts on), and the
command line built on it."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

import wallmo
from wallmo import analysis
from wallmo.robot.params import DEFAULT
from wallmo.system.masters.run import file_sha256, read_csv


def test_import_wallmo_loads_neither_the_system_layer_nor_fmpy():
    code = ("import sys, wallmo; print(sorted(m for m in sys.modules if m.startswith(('wallmo.system', "
            "'wallmo.api', 'fmpy', 'pythonfmu', 'lxml', 'matplotlib')))); print(callable(wallmo.run))")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert p.stdout.splitlines() == ["[]", "True"]


@pytest.fixture(scope="module")
def lift(built):
    return wallmo.run("lift", "robust", ssp=built["ssp"], payload=130.0)


def test_run_gives_result_table_summary_and_provenance(built, lift):
    assert isinstance(lift, wallmo.Result) and lift.ok and lift.error is None
    assert (lift.scenario, lift.strategy, lift.master) == ("lift", "robust", "fmpy")
    assert len(lift.data) == 250 and lift.data["time"][0] == pytest.approx(1e-3)
    assert {"path_error_mm", "angle_error_mrad"} <= set(lift.table.dtype.names)
    assert lift.summary["max_path_error_mm"] == pytest.approx(np.nanmax(lift.table["path_error_mm"]))
    assert lift.summary["max_path_error_mm"] <= 1.5
    assert lift.summary["lift_time_0.3m_s"] == analysis.time_to_reach(lift.data, "y", 0.3)
    prov = lift.provenance
    assert prov["ssp"] == {"file": "WallMo.ssp", "sha256": file_sha256(built["ssp"])}
    assert prov["parameters"]["payload"] == 130.0 and prov["strategies"] == ["robust"]
    assert prov["fmu_parameters"]["robust"]["plant.payload"] == 130.0
    assert "components" not in prov


def test_helpers(lift):
    pos, ang = wallmo.path_error(lift)
    assert np.isnan(pos[0]) and np.all(np.isfinite(pos[1:]))
    assert np.array_equal(pos, lift.path_error()[0], equal_nan=True)
    assert np.nanmax(pos) * 1e3 == pytest.approx(lift.summary["max_path_error_mm"])
    assert wallmo.efforts_within_limits(lift) and wallmo.end_stop_time(lift) == 0.0
    assert wallmo.nan_values(lift) == 0
    bad = lift.data.copy()
    bad["tau1"][10] = DEFAULT.tau_max[0] * 1.01
    bad["x"][5] = np.nan
    assert not wallmo.efforts_within_limits(bad) and wallmo.nan_values(bad) == 1


def test_install_targets(built):
    r = wallmo.run("install", "robust", ssp=built["ssp"])
    t = wallmo.targets("install")
    assert set(t) >= {"rail_x", "seat_y", "theta"}
    miss, dth = wallmo.target_miss(r, t)
    assert miss * 1e3 == pytest.approx(r.summary["target_miss_mm"])
    assert wallmo.targets_hit(r, t) == r.summary["targets_hit"] is True
    assert not wallmo.targets_hit(r, t, position=miss / 2)
    assert wallmo.targets("lift") == {}


def test_a_run_makes_its_scenario_once(built, monkeypatch):
    """wallmo.run makes the scenario with the run's parameters once and hands it down; the
    built-in stick it is compared with is made at most once in a process."""
    from wallmo.operation import scenarios

    calls = []
    get = scenarios.get
    monkeypatch.setattr(scenarios, "get", lambda name, **params: calls.append((name, params)) or get(name, **params))
    for _ in range(2):
        wallmo.run("lift", ssp=built["ssp"], payload=100.0, stop_time=0.01)
    assert [c for c in calls if c[1]] == [("lift", {"payload": 100.0, "stop_time": 0.01})] * 2
    assert calls.count(("lift", {})) <= 1


def test_compare_runs_each_strategy(built):
    runs = wallmo.compare("lift", ["nominal", "robust"], ssp=built["ssp"], stop_time=0.1)
    assert list(runs) == ["nominal", "robust"]
    assert runs["nominal"].summary["max_path_error_mm"] > runs["robust"].summary["max_path_error_mm"]


def test_errors_are_one_line(built):
    with pytest.raises(wallmo.RunError, match="payload = 'x' is not allowed"):
        wallmo.run("lift", ssp=built["ssp"], payload="x")


#: (what is called, what its one line says, the master it needs)
START_UP_FAILURES = [
    (lambda ssp, fmu: wallmo.run("lift", master="nope", ssp=ssp), "master 'nope' is not one of fmpy, libcosim", None),
    (lambda ssp, fmu: wallmo.run("lift", ssp=ssp, fmus={"arm": fmu}), "no component 'arm'", None),
    (lambda ssp, fmu: wallmo.check_fmu("arm", fmu, ssp=ssp), "no component 'arm'", None),
    (lambda ssp, fmu: wallmo.check_fmu("plant", fmu, ssp=ssp, scenario="nope"), "unknown scenario 'nope'", None),
    (lambda ssp, fmu: wallmo.run("lift", ssp=ssp, payload=500.0),
     "payload = 500.0 kg is outside the allowed range [40, 130] kg (before the first step)", None),
    (lambda ssp, fmu: wallmo.run("lift", master="libcosim", ssp=ssp, payload=500.0),
     "payload = 500.0 kg is outside the allowed range [40, 130] kg (before the first step)", "libcosimpy"),
    (lambda ssp, fmu: wallmo.compare("lift", ssp=ssp, payload=500.0), "outside the allowed range", None),
]


@pytest.mark.parametrize("call, text, needs", START_UP_FAILURES,
                         ids=["master", "component", "check_fmu component", "check_fmu scenario", "payload",
                              "payload libcosim", "compare payload"])
def test_every_start_up_failure_is_a_run_error(built, call, text, needs):
    """A plain RunError, one line; not RunFailed (that is a run that made steps); the FMI call
    and status of a refused value are the error's detail, not its message."""
    if needs:
        pytest.importorskip(needs)
    with pytest.raises(wallmo.RunError) as e:
        call(built["ssp"], built["WallMoPlant"])
    assert type(e.value) is wallmo.RunError and text in str(e.value) and "\n" not in str(e.value)
    assert "fmi2" not in str(e.value) and "status" not in str(e.value)
    if "payload" in text:
        assert e.value.detail == "fmi2ExitInitializationMode failed with status 3 (error)"


def test_without_a_checkout_to_build_from_a_run_is_a_run_error(monkeypatch, tmp_path):
    from wallmo.system.fmu_build import sources

    monkeypatch.setattr(sources, "SUPPORT", tmp_path / "fmus" / "common" / "wallmo_fmu_support.py")
    with pytest.raises(wallmo.RunError, match=r"cannot build the FMUs: .*wallmo_fmu_support\.py is missing"):
        wallmo.run("lift")


def test_compare_takes_no_single_strategy(built):
    with pytest.raises(TypeError, match=r"compare\(\) runs every strategy .* wallmo.run\(..., strategy=...\)"):
        wallmo.compare("lift", strategy="robust", ssp=built["ssp"])


#: Each bad FMU file and what its one line says.
BAD_FMUS = [("not_a_zip.fmu", "not_a_zip.fmu: not a zip archive, so not an FMU (corrupt or truncated?)"),
            ("truncated.fmu", "truncated.fmu: not a zip archive, so not an FMU (corrupt or truncated?)"),
            ("no_md.fmu", "no_md.fmu: not an FMU: the archive has no modelDescription.xml")]


@pytest.mark.parametrize("name, text", BAD_FMUS)
@pytest.mark.parametrize("call", ["run", "check_fmu"])
def test_a_file_that_is_not_an_fmu_is_a_run_error(built, bad_fmus, name, text, call):
    with pytest.raises(wallmo.RunError) as e:
        if call == "run":
            wallmo.run("lift", ssp=built["ssp"], fmus={"plant": bad_fmus / name})
        else:
            wallmo.check_fmu("plant", bad_fmus / name, ssp=built["ssp"])
    assert text in str(e.value) and str(e.value).endswith("(for the plant)")


def test_wallmo_api_is_reachable_and_all_names_docs_api_lists_are_exported():
    """``wallmo.api`` after a bare ``import wallmo`` (in a fresh interpreter, where nothing else
    imported it), and every ``wallmo.NAME`` of docs/api.md (the Python API's page) and the README in both
    ``wallmo.__all__`` and ``wallmo.api.__all__``."""
    import re
    from pathlib import Path

    code = "import wallmo; print(wallmo.api.__name__, wallmo.api.run is wallmo.run)"
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert p.stdout.split() == ["wallmo.api", "True"]
    root = Path(__file__).resolve().parents[2]
    section = (root / "docs" / "api.md").read_text() + (root / "README.md").read_text()
    names = {n for n in re.findall(r"\bwallmo\.([A-Za-z_]\w*)", section) if not n.startswith("_")} - {"api"}
    assert {"FIELDS", "UNITS", "run", "RunFailed"} <= names
    assert names <= set(wallmo.__all__) and names <= set(wallmo.api.__all__)
    assert set(wallmo.api.__all__) == set(wallmo.__all__) - {"DEFAULT", "RobotParams", "simulate"}


def test_command_line_writes_what_the_api_returns(built, lift, tmp_path):
    p = subprocess.run([sys.executable, "-m", "wallmo", "run", "lift", "--strategy", "robust", "--payload",
                        "130", "--ssp", str(built["ssp"]), "--out", str(tmp_path)], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    csv = read_csv(tmp_path / "results.csv")
    for f in csv.dtype.names:
        assert np.allclose(csv[f], lift.table[f], rtol=1e-15, atol=0, equal_nan=True), f
    doc = json.loads((tmp_path / "summary.json").read_text())
    assert doc["provenance"] == json.loads(json.dumps(wallmo.api.json_value(lift.provenance)))
