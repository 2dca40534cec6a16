"""The SSP under libcosim (the second master): it applies the SSD's bindings itself and agrees with fmpy."""
import json
import subprocess
import sys

import numpy as np
import pytest

from tests.optional import need

need("libcosimpy")

from wallmo.system.ssp import format as ssp_mod  # noqa: E402
from wallmo.system.masters.cosim_libcosim import applies_unchanged, run_libcosim  # noqa: E402
from wallmo.system.masters.resolved_scenario import resolve  # noqa: E402
from wallmo.system.masters.run import RunError, read_csv, run_fmpy  # noqa: E402

POSE = ("x", "y", "theta")


def max_diff(a, b, fields) -> float:
    return max(float(np.max(np.abs(a[f].astype(float) - b[f].astype(float)))) for f in fields)


@pytest.mark.parametrize("scenario, strategy", [("lift", "paper"), ("install", "nominal")])
def test_libcosim_agrees_with_fmpy(built, scenario, strategy):
    """The tool path within 1e-6 m / 1e-6 rad, every other signal within 1e-6 of its scale,
    time labels aligned (fmpy's row labelled t holds t + h; both results start at t = h).
    libcosim starts the inputs at the initialised outputs, fmpy at 0.0: the FMUs make that
    irrelevant (the controller ignores its first step's inputs)."""
    lc = run_libcosim(built["ssp"], scenario, strategy)
    fm = run_fmpy(built["ssp"], scenario, strategy)
    assert lc.master == "libcosim" and len(lc.data) == len(fm.data)
    assert np.array_equal(lc.data["time"], fm.data["time"])
    assert max_diff(lc.data, fm.data, POSE) <= 1e-6
    for f in lc.data.dtype.names:
        scale = max(1.0, float(np.max(np.abs(fm.data[f].astype(float)))))
        assert max_diff(lc.data, fm.data, [f]) <= 1e-6 * scale, f
    assert lc.summary["max_path_error_mm"] == pytest.approx(fm.summary["max_path_error_mm"], abs=1e-6)


def test_wallmo_ssp_runs_unchanged_for_install_and_rebound_otherwise(built):
    assert applies_unchanged(built["ssp"], resolve("install", "nominal", {}).values)
    assert not applies_unchanged(built["ssp"], resolve("lift", "nominal", {}).values)
    assert not applies_unchanged(built["ssp"], resolve("install", "paper", {}).values)


def test_libcosim_applies_the_component_bindings_itself(built, tmp_path):
    """A copy whose SSD binds other values (nothing set through the API): libcosim starts the
    FMUs from the bindings, and the run equals fmpy given the same values as parameter_set."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    values = resolve("lift", "paper", {"payload": 130.0}).values
    values["joystick.scenario"] = 1          # the lift profile, by id (a payload alone leaves it)
    ssp = ssp_mod.rebind_ssp(built["ssp"], values, tmp_path / "bound.ssp")
    assert ssp_mod.bound_values(ssp) == values and ssp_mod.check_ssp(ssp) == []
    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_ssp_file(str(ssp))
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    slaves = {s.name.decode(): s.index for s in ex.slave_infos()}
    refs = {c: {v.name.decode(): v.reference for v in ex.slave_variables(i)} for c, i in slaves.items()}
    assert ex.step()
    assert obs.last_real_values(slaves["plant"], [refs["plant"]["payload"]]) == [130.0]
    assert obs.last_integer_values(slaves["controller"], [refs["controller"]["strategy"]]) == [1]
    assert obs.last_real_values(slaves["controller"], [refs["controller"]["s_max_lift"]]) == [3.0]
    del ex
    lc = run_libcosim(ssp, "lift", "paper", payload=130.0, stop_time=0.1)
    fm = run_fmpy(built["ssp"], "lift", "paper", payload=130.0, stop_time=0.1)
    assert max_diff(lc.data, fm.data, POSE) <= 1e-6


def test_a_custom_profile_runs_under_libcosim(built):
    lc = run_libcosim(built["ssp"], "lift", "nominal", alpha=-0.5, stop_time=0.1)
    fm = run_fmpy(built["ssp"], "lift", "nominal", alpha=-0.5, stop_time=0.1)
    assert max_diff(lc.data, fm.data, POSE + ("alpha", "s")) <= 1e-6 and lc.data["s"].min() < 0


def test_libcosim_refuses_a_step_that_is_not_whole_nanoseconds(built):
    with pytest.raises(RunError, match="whole number of nanoseconds"):
        run_libcosim(built["ssp"], "lift", step=1e-3 + 5e-10, stop_time=10 * (1e-3 + 5e-10))


def test_cli_run_with_master_libcosim(built, tmp_path):
    p = subprocess.run([sys.executable, "-m", "wallmo", "run", "lift", "--master", "libcosim", "--ssp",
                        str(built["ssp"]), "--out", str(tmp_path)], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert "libcosim master" in p.stdout
    data = read_csv(tmp_path / "results.csv")
    units = (tmp_path / "results.units.csv").read_text().splitlines()
    header = (tmp_path / "results.csv").read_text().splitlines()[0].replace('"', "").split(",")
    assert units[0] == "column,unit" and [u.split(",")[0] for u in units[1:]] == header
    assert {"time,s", "q2,m", "tau1,N.m", "s,m|rad", "sat1,1"} <= set(units)
    assert f"wrote {tmp_path / 'results.units.csv'}" in p.stdout
    fm = run_fmpy(built["ssp"], "lift", "nominal")
    assert max_diff(data, fm.data, POSE) <= 1e-6
    assert json.loads((tmp_path / "summary.json").read_text())["nominal"]["max_path_error_mm"] > 10


def test_an_fmu_error_under_libcosim_is_one_line(built, tmp_path):
    p = subprocess.run([sys.executable, "-m", "wallmo", "run", "lift", "--master", "libcosim", "--payload",
                        "200", "--ssp", str(built["ssp"]), "--out", str(tmp_path)], capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 1 and "Traceback" not in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1, p.stderr
    assert p.stderr.startswith("wallmo: error: ") and "payload = 200.0 kg is outside the allowed range" in p.stderr
