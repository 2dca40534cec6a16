"""`wallmo accept` with candidates a new user writes: plain pythonfmu slaves, built here with
pythonfmu's FmuBuilder and nothing of wallmo's.  pythonfmu 0.7.0 cannot declare units, so none
of them has any: `wallmo check` warns of each, and they run.
"""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.system.test_accept import accept
from wallmo.acceptance.cases import CASES, RunCase

#: The controller's connectors as the SSD wires them (a user reads them off `wallmo check`).
HEADER = '''
from pythonfmu import Boolean, Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real

IN, OUT, PAR = Fmi2Causality.input, Fmi2Causality.output, Fmi2Causality.parameter


class {name}(Fmi2Slave):
    description = "a user's controller"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.s_max_move, self.s_max_slide, self.s_max_lift = 0.1, 0.1, 0.05
        self.mode, self.alpha, self.knob = 0, 0.0, 0.0
        for n in ("q", "qd", "tau", "qd_ref"):
            for i in (1, 2, 3):
                setattr(self, f"{{n}}{{i}}", 0.0)
        for i in (1, 2, 3):
            setattr(self, f"sat{{i}}", False)
        self.s = self.s_dot = self.x_ref = self.y_ref = self.theta_ref = 0.0
        self.lead = 0
        for n in ("s_max_move", "s_max_slide", "s_max_lift"):
            self.register_variable(Real(n, causality=PAR, variability=Fmi2Variability.fixed))
        self.register_variable(Integer("mode", causality=IN, variability=Fmi2Variability.discrete))
        for n in ("alpha", "knob", "q1", "q2", "q3", "qd1", "qd2", "qd3", "tau1", "tau2", "tau3"):
            self.register_variable(Real(n, causality=IN))
        for i in (1, 2, 3):
            self.register_variable(Boolean(f"sat{{i}}", causality=IN, variability=Fmi2Variability.discrete))
        for n in {outputs}:       # initial exact: else fmpy's validation rejects the ModelStructure
            self.register_variable(Real(n, causality=OUT, initial=Fmi2Initial.exact))
        self.register_variable(Integer("lead", causality=OUT, variability=Fmi2Variability.discrete,
                                       initial=Fmi2Initial.exact))
'''
ALL_OUTPUTS = ("qd_ref1", "qd_ref2", "qd_ref3", "s", "s_dot", "x_ref", "y_ref", "theta_ref")
#: The outputs of a controller that reports no reference (no x_ref, y_ref, theta_ref).
NO_REFERENCE = ("qd_ref1", "qd_ref2", "qd_ref3", "s", "s_dot")

#: Never moves, and leaves its reference outputs (x_ref, y_ref, theta_ref) at 0.
STILL = '''
    def do_step(self, t, h):
        return True
'''
#: Drives joint 2 (the Lift's prismatic joint) against the stick: qd_ref2 = -alpha * knob * 0.3.
WRONG_WAY = '''
    def do_step(self, t, h):
        self.qd_ref2 = -self.alpha * self.knob * 0.3
        self.qd_ref1 = self.qd_ref3 = 0.0
        return True
'''
#: Naive: joint 2's speed straight from the stick in Lift (q2 up); built with no reference outputs.
NAIVE = '''
    def do_step(self, t, h):
        self.qd_ref2 = self.alpha * self.knob * 0.3 if self.mode == 3 else 0.0
        self.qd_ref1 = self.qd_ref3 = 0.0
        return True
'''


def build(tmp: Path, name: str, body: str, outputs=ALL_OUTPUTS) -> Path:
    """The slave ``HEADER + body`` as ``tmp/<name>.fmu``, built by pythonfmu's FmuBuilder."""
    script = tmp / f"{name.lower()}.py"
    script.write_text(HEADER.format(name=name, outputs=tuple(outputs)) + body)
    code = "import sys; from pythonfmu import FmuBuilder; FmuBuilder.build_FMU(sys.argv[1], dest=sys.argv[2])"
    p = subprocess.run([sys.executable, "-c", code, str(script), str(tmp)], capture_output=True, text=True, cwd=tmp)
    assert p.returncode == 0, p.stdout + p.stderr
    return tmp / f"{name}.fmu"


@pytest.fixture(scope="module")
def plain(tmp_path_factory) -> dict[str, Path]:
    tmp = tmp_path_factory.mktemp("plain")
    return {"still": build(tmp, "StillController", STILL),
            "wrong_way": build(tmp, "WrongWayController", WRONG_WAY),
            "naive": build(tmp, "NaiveController", NAIVE, outputs=NO_REFERENCE)}


#: One stroke of each primitive and direction, at 130 kg, and install.
SUBSET = ("install", "lift+3-130kg", "lift-3-130kg", "slide+3-130kg", "slide-3-130kg",
          "move+1.5-130kg", "move-1.5-130kg")
STROKES = [c.id for c in CASES if isinstance(c, RunCase) and c.study_case is not None]


@pytest.mark.parametrize("name", ["still", "wrong_way"])
def test_a_controller_that_does_not_make_progress_fails_every_stroke_it_runs(built, plain, tmp_path, name):
    p, got = accept(tmp_path, "--ssp", built["ssp"], "--fmu", f"controller={plain[name]}",
                    "-k", " or ".join(SUBSET))
    assert p.returncode == 1
    assert set(got) == set(SUBSET) and all(got[c].outcome == "failed" for c in SUBSET), got
    for c in SUBSET[1:]:
        assert "no progress: the panel" in got[c].message, (c, got[c].message)
    if name == "still":         # the panel is on its path; its x_ref = 0 decides nothing
        assert all("path error" not in got[c].message for c in SUBSET[1:])
    else:
        assert "the wrong way" in got["lift+3-130kg"].message and "the wrong way" in got["lift-3-130kg"].message


@pytest.mark.long
@pytest.mark.parametrize("name", ["still", "wrong_way"])
def test_a_controller_that_does_not_make_progress_fails_all_24_strokes(built, plain, tmp_path, name):
    p, got = accept(tmp_path, "--ssp", built["ssp"], "--fmu", f"controller={plain[name]}")
    assert p.returncode == 1
    assert [c for c in STROKES if got[c].outcome != "failed" or "no progress" not in got[c].message] == []


#: A joystick of its own: the Lift stick, full in 0.02 s, until it raises at t = 0.1 s.
RAISING_JOYSTICK = '''
from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real


class RaisingJoystick(Fmi2Slave):
    description = "a user's joystick"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.scenario = 1
        self.mode, self.alpha, self.knob = 3, 0.0, 1.0
        self.x = self.y = self.theta = 0.0
        self.register_variable(Integer("scenario", causality=Fmi2Causality.parameter,
                                       variability=Fmi2Variability.fixed))
        self.register_variable(Integer("mode", causality=Fmi2Causality.output, variability=Fmi2Variability.discrete,
                                       initial=Fmi2Initial.exact))
        for n in ("alpha", "knob"):
            self.register_variable(Real(n, causality=Fmi2Causality.output, initial=Fmi2Initial.exact))
        for n in ("x", "y", "theta"):
            self.register_variable(Real(n, causality=Fmi2Causality.input))

    def do_step(self, t, h):
        if t + h > 0.1:
            raise RuntimeError(f"stick cable unplugged at t = {t:.3f} s")
        self.alpha = min(1.0, (t + h) / 0.02)
        return True
'''


def read_csv(path: Path) -> np.ndarray:
    """A results.csv with every column, as fmpy reads it."""
    from fmpy.util import read_csv as fmpy_read_csv

    return fmpy_read_csv(str(path))


def wallmo_cli(*args):
    return subprocess.run([sys.executable, "-m", "wallmo", *map(str, args)], capture_output=True, text=True,
                          timeout=600)


def test_a_naive_controller_without_units_or_reference_is_checked_run_and_judged_on_the_panel(
        built, plain, tmp_path):
    """Joint 2 straight from the stick, no units and no x_ref, y_ref, theta_ref: check warns of
    both and finds no problem; the run goes, with its path error against a reference it does not
    have not reported (not 0, not the panel's distance from the origin); the verdicts are the
    panel's (millimetres off the Lift's path, a share of the distance asked); NaN from the stick
    is handed on."""
    fmu, ssp = plain["naive"], built["ssp"]
    p = wallmo_cli("check", ssp, "--fmu", f"controller={fmu}")
    assert p.returncode == 0, p.stdout + p.stderr
    warned = [line for line in p.stdout.splitlines() if line.startswith("warning: ")]
    assert f"warning: {fmu}: connector controller.q2: unit not declared (the SSD's is m)" in warned
    reference = [w for w in warned if "outputs no reference" in w]
    assert reference == [f"warning: {fmu}: the controller outputs no reference (x_ref, y_ref, theta_ref): it "
                         "runs, and the path error against its own reference (path_error_mm, angle_error_mrad, "
                         "the summary's max path and angle error) is not reported; acceptance measures the panel "
                         "against the scenario's path"]
    assert p.stdout.splitlines()[-1].startswith(f"{fmu}: 0 problem(s) as the controller in scenario install")

    out = tmp_path / "run"
    p = wallmo_cli("run", "lift", "--ssp", ssp, "--fmu", f"controller={fmu}", "--payload", "130", "--out", out)
    assert p.returncode == 0, p.stdout + p.stderr
    assert [line.split()[-2:] for line in p.stdout.splitlines() if line.startswith("max path error")] == \
        [["not", "reported"]]
    assert "NaN values" in p.stdout and [line.split()[-1] for line in p.stdout.splitlines()
                                         if line.startswith("NaN values")] == ["0"]
    summary = json.loads((out / "summary.json").read_text())["NaiveController"]
    assert summary["max_path_error_mm"] is None and summary["max_angle_error_mrad"] is None
    assert summary["nan_values"] == 0
    data = read_csv(out / "results.csv")
    assert np.all(np.isnan(data["x_ref"])) and np.all(np.isnan(data["path_error_mm"]))
    assert np.all(np.isnan(data["angle_error_mrad"]))
    assert data["y"][-1] - data["y"][0] > 0.01                  # it lifts the panel
    assert (out / "tracking.png").is_file()

    p, got = accept(tmp_path / "accept", "--ssp", ssp, "--fmu", f"controller={fmu}",
                    "-k", "interface or lift+3-130kg or lift-3-130kg or bad-inputs-controller")
    assert p.returncode == 1
    assert got["interface"].outcome == "passed"
    for c in ("lift+3-130kg", "lift-3-130kg"):
        assert got[c].outcome == "failed" and "path error" in got[c].message
        err = float(got[c].message.split("path error ")[1].split(" mm")[0])
        assert 1.5 < err < 100, got[c].message           # the panel's, not 1.7e3 mm from x_ref = 0
    assert "travelled 120 mm along the path of the 300 mm" in got["lift+3-130kg"].message
    assert "hands on qd_ref2 = nan" in got["bad-inputs-controller"].message


def test_a_controller_without_reference_runs_under_libcosim_too(built, plain):
    import wallmo

    r = wallmo.run("lift", master="libcosim", ssp=built["ssp"], fmus={"controller": plain["naive"]})
    assert np.all(np.isnan(r.data["x_ref"])) and np.isnan(r.summary["max_path_error_mm"])
    assert r.summary["nan_values"] == 0 and r.data["y"][-1] > r.data["y"][0]


@pytest.fixture(scope="module")
def raising_joystick(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("joystick")
    (tmp / "raisingjoystick.py").write_text(RAISING_JOYSTICK)
    code = "import sys; from pythonfmu import FmuBuilder; FmuBuilder.build_FMU(sys.argv[1], dest=sys.argv[2])"
    p = subprocess.run([sys.executable, "-c", code, str(tmp / "raisingjoystick.py"), str(tmp)],
                       capture_output=True, text=True, cwd=tmp)
    assert p.returncode == 0, p.stdout + p.stderr
    return tmp / "RaisingJoystick.fmu"


def test_a_joystick_of_its_own_is_probed_and_its_failure_shown(built, raising_joystick, tmp_path):
    """--quick with a joystick candidate probes that joystick; its raise mid-run fails the runs
    with its own message, the status and the time, in the verdict and in the report (it ignores
    the panel pose it is given, so a NaN pose changes nothing it hands on: it copes)."""
    p, got = accept(tmp_path, "--ssp", built["ssp"], "--fmu", f"joystick={raising_joystick}", "--quick")
    assert p.returncode == 1
    assert set(got) == {"interface", "install", "lift+3-130kg", "startup-hold", "bad-inputs-controller",
                        "bad-inputs-joystick"}
    assert got["bad-inputs-joystick"].outcome == "passed"
    report = (tmp_path / "summary.md").read_text()
    for c in ("install", "lift+3-130kg"):
        assert got[c].outcome == "failed"
        assert "the run failed: joystick: " in got[c].message
        assert "RuntimeError('stick cable unplugged at t = 0.099 s') (raised in doStep); stopped at " \
               "t = 0.099 s" in got[c].message, got[c].message
        row = next(line for line in report.splitlines() if line.startswith(f"| {c} | failed |"))
        assert "RuntimeError('stick cable unplugged at t = 0.099 s')" in row, row
