"""`wallmo accept` and the acceptance suite (wallmo.acceptance): a quick subset in the default
suite, every case for our strategies as a long test."""
from __future__ import annotations

import os
import subprocess
import sys

import pytest

from wallmo.acceptance.cases import CASES, QUICK, RunCase
from wallmo.acceptance.report import read_junit

STROKES = {c.id for c in CASES if isinstance(c, RunCase) and c.study_case is not None}


def accept(out, *args, env=None):
    p = subprocess.run([sys.executable, "-m", "wallmo", "accept", "--out", str(out), *map(str, args)],
                       capture_output=True, text=True, timeout=1800, env=env)
    outcomes = {o.case: o for o in read_junit(out / "junit.xml")} if (out / "junit.xml").is_file() else {}
    return p, outcomes


def test_quick_subset_passes_with_our_robust_components(built, tmp_path):
    p, got = accept(tmp_path, "--ssp", built["ssp"], "--quick")
    assert p.returncode == 0, p.stdout + p.stderr
    assert set(got) == set(QUICK) and all(o.outcome == "passed" for o in got.values())
    summary = (tmp_path / "summary.md").read_text()
    assert "passed 5, failed 0" in summary and "| install | passed |  |" in summary
    assert not (tmp_path / "plots").exists()


def test_nominal_fails_a_saturation_case_with_its_reason_and_plot(built, tmp_path):
    p, got = accept(tmp_path, "--ssp", built["ssp"], "--strategy", "nominal", "-k", "lift+3-130kg or install",
                    "--junitxml", tmp_path / "junit.xml")
    assert p.returncode == 1
    assert got["install"].outcome == "passed" and got["lift+3-130kg"].outcome == "failed"
    assert "path error" in got["lift+3-130kg"].message and "(limit 1.5 mm)" in got["lift+3-130kg"].message
    summary = (tmp_path / "summary.md").read_text()
    assert "| lift+3-130kg | failed | path error" in summary
    assert "![lift+3-130kg](plots/lift+3-130kg.png)" in summary and (tmp_path / "plots/lift+3-130kg.png").is_file()


def test_a_controller_of_its_own_fails_what_it_should(built, candidates, tmp_path):
    p, got = accept(tmp_path, "--ssp", built["ssp"], "--fmu", f"controller={candidates['plain']}",
                    "-k", "interface or install or lift+3-130kg or startup-hold or bad-inputs-controller")
    assert p.returncode == 1
    assert {c: o.outcome for c, o in got.items()} == {
        "interface": "passed", "install": "passed", "lift+3-130kg": "failed", "startup-hold": "failed",
        "bad-inputs-controller": "failed"}
    assert "at an end stop" in got["lift+3-130kg"].message            # no workspace guard
    assert "(no valid state)" in (tmp_path / "summary.md").read_text()
    assert "fmi2OK and it hands on qd_ref1 = nan" in got["bad-inputs-controller"].message


@pytest.mark.parametrize("name", ["missing_input", "wrong_unit"])
def test_a_misfit_fails_every_run_with_the_reason(built, candidates, tmp_path, name):
    p, got = accept(tmp_path, "--ssp", built["ssp"], "--fmu", f"controller={candidates[name]}",
                    "-k", "interface or install")
    assert p.returncode == 1
    assert got["interface"].outcome == got["install"].outcome == "failed"
    assert "connector controller.q2" in got["interface"].message
    assert "cannot run" in got["install"].message and "connector controller.q2" in got["install"].message


def test_pytest_directly_with_the_candidate_from_the_environment(built, candidates, tmp_path):
    """The suite without the wrapper: pytest's own command line, the candidate in WALLMO_ACCEPT_FMU."""
    env = {**os.environ, "WALLMO_ACCEPT_FMU": f"controller={candidates['renamed']}",
           "WALLMO_ACCEPT_SSP": str(built["ssp"])}
    p = subprocess.run([sys.executable, "-m", "pytest", "-p", "no:cacheprovider", "--rootdir", str(tmp_path),
                        "-c", os.devnull, "--pyargs", "wallmo.acceptance", "-k", "interface or install",
                        f"--junitxml={tmp_path / 'r.xml'}"], capture_output=True, text=True, env=env, cwd=tmp_path)
    assert p.returncode == 0, p.stdout + p.stderr
    assert [o.outcome for o in read_junit(tmp_path / "r.xml")] == ["passed", "passed"]


@pytest.mark.long
@pytest.mark.parametrize("strategy", ["robust", "nominal", "paper"])
def test_every_case_for_our_strategies(built, tmp_path, strategy):
    """Robust passes every case; nominal and paper fail every saturation stroke and nothing else
    (docs/acceptance.md gives each one's reasons); paper's Lift up at 90 kg stays within 1.5 mm
    of the path but takes the panel down, the wrong way."""
    p, got = accept(tmp_path, "--ssp", built["ssp"], "--strategy", strategy)
    assert len(got) == len(CASES) + 1
    failed = {c for c, o in got.items() if o.outcome != "passed"}
    if strategy == "robust":
        assert p.returncode == 0 and not failed
    else:
        assert p.returncode == 1 and failed == STROKES
        assert all("path error" in got[c].message or "angle error" in got[c].message for c in failed)
    if strategy == "paper":
        for c in ("lift+3-90kg", "lift+4.32-90kg"):
            assert "path error" not in got[c].message and "no progress" in got[c].message
            assert "the wrong way" in got[c].message


def test_ctrl_c_while_accept_starts(built, tmp_path):
    from tests.system.test_cli_errors import interrupted_at

    interrupted_at("parse", tmp_path, "accept", "--ssp", str(built["ssp"]), "--out", str(tmp_path / "out"))
    assert not (tmp_path / "out" / "summary.md").exists()


def test_ctrl_c_while_the_cases_run(built, tmp_path):
    """Ctrl-C on a terminal (the whole process group) once the suite has started its first case:
    the suite's pytest never sees it (no second report), wallmo ends it: one line, status 130,
    no summary."""
    import signal

    out = tmp_path / "out"
    p = subprocess.Popen([sys.executable, "-m", "wallmo", "accept", "--ssp", str(built["ssp"]), "--out", str(out)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
                         env={**os.environ, "PYTHONUNBUFFERED": "1"})
    seen = ""
    while "test_acceptance.py" not in seen:         # pytest names the file as its first case starts
        c = p.stdout.read(1)
        assert c, (seen, p.stderr.read())
        seen += c
    os.killpg(p.pid, signal.SIGINT)
    stdout, stderr = p.communicate(timeout=300)
    assert (p.returncode, stderr) == (130, "wallmo: interrupted\n"), (seen + stdout, stderr)
    assert "KeyboardInterrupt" not in seen + stdout
    assert not (out / "summary.md").exists()


def test_a_k_expression_matching_no_case_says_so(built, tmp_path):
    p, got = accept(tmp_path / "acc", "--ssp", built["ssp"], "-k", "no-such-case")
    assert p.returncode == 1 and got == {}
    assert p.stderr.strip().splitlines()[-1] == ("wallmo: error: -k 'no-such-case' matches no acceptance "
                                                 "case (docs/acceptance.md lists them)")
    assert "Traceback" not in p.stderr + p.stdout


@pytest.mark.parametrize("where, text", [("a_file/junit.xml", "a_file: File exists"),
                                         ("a_folder", "a_folder: is a folder")])
def test_an_unwritable_junitxml_is_refused_before_the_suite_runs(built, tmp_path, where, text):
    (tmp_path / "a_file").write_text("not a folder")
    (tmp_path / "a_folder").mkdir()
    p, got = accept(tmp_path / "acc", "--ssp", built["ssp"], "--quick", "--junitxml", tmp_path / where)
    assert p.returncode == 1 and p.stdout == "" and got == {}      # pytest never started
    assert p.stderr.startswith("wallmo: error: ") and p.stderr.count("\n") == 1 and text in p.stderr
    assert not (tmp_path / "acc").exists()
