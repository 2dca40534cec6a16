"""The wallmo command line, end to end, in a subprocess like a user."""
import json
import subprocess
import sys

import numpy as np

from wallmo.system.masters.run import read_csv


def wallmo(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "wallmo", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=300)


def test_run_writes_results_summary_and_plots(built, tmp_path):
    out = tmp_path / "out"
    p = wallmo("run", "lift", "--strategy", "paper", "--ssp", str(built["ssp"]), "--out", str(out))
    assert p.returncode == 0, p.stderr
    assert "max path error [mm]" in p.stdout and "leader switches" in p.stdout
    data = read_csv(out / "results.csv")
    assert len(data) == 250 and data["time"][0] == 0.001
    summary = json.loads((out / "summary.json").read_text())["paper"]
    assert summary["max_path_error_mm"] < 5
    for png in ("tracking.png", "joints.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_compare_runs_both_strategies(built, tmp_path):
    p = wallmo("compare", "lift", "--ssp", str(built["ssp"]), "--out", str(tmp_path))
    assert p.returncode == 0, p.stderr
    header = p.stdout.splitlines()[1]
    assert "nominal" in header and "paper" in header
    nom = read_csv(tmp_path / "results_nominal.csv")
    pap = read_csv(tmp_path / "results_paper.csv")
    assert np.max(np.abs(nom["x"] - nom["x"][0])) > 10 * np.max(np.abs(pap["x"] - pap["x"][0]))


def test_errors_are_one_line_without_traceback(built, tmp_path):
    for args in (["run", "nope", "--ssp", str(built["ssp"])],
                 ["run", "lift", "--set", "speed=3", "--ssp", str(built["ssp"])],
                 ["run", "lift", "--ssp", str(tmp_path / "missing.ssp")]):
        p = wallmo(*args, "--out", str(tmp_path / "o"))
        assert p.returncode == 1
        assert "Traceback" not in p.stderr
        assert len(p.stderr.strip().splitlines()) == 1 and p.stderr.startswith("wallmo: error:")


def test_check_passes_the_built_ssp(built):
    p = wallmo("check", str(built["ssp"]))
    assert p.returncode == 0 and "0 problem(s)" in p.stdout
