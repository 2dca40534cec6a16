"""Candidates a new user writes with plain pythonfmu (no units, no ranges, no FMI front end), built
here with pythonfmu's FmuBuilder and no project helper, meeting `wallmo check`, `fmu add-units`,
`run` and `compare` (and the API) as that user would."""
from __future__ import annotations

import gc

import hashlib
import json
import re
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import pytest
from fmpy.validation import validate_fmu

import wallmo

#: A controller of its own: it commands zero joint speeds (it never moves the arm).  FAIL_AT
#: [s] and MESSAGE: from then on each step raises RuntimeError(MESSAGE); OMIT: an output it
#: leaves out of its interface.
CONTROLLER = '''
from pythonfmu import Boolean, Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real

IN, OUT, PAR = Fmi2Causality.input, Fmi2Causality.output, Fmi2Causality.parameter
FAIL_AT, MESSAGE, OMIT = {fail_at!r}, {message!r}, {omit!r}


class {name}(Fmi2Slave):
    description = "zero joint speeds"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.s_max_move = self.s_max_slide = self.s_max_lift = 1.0
        self.mode, self.alpha, self.knob, self.lead = 0, 0.0, 0.0, 0
        for n in ("q1", "q2", "q3", "qd1", "qd2", "qd3", "tau1", "tau2", "tau3", "qd_ref1", "qd_ref2", "qd_ref3",
                  "s", "s_dot", "x_ref", "y_ref", "theta_ref"):
            setattr(self, n, 0.0)
        self.sat1 = self.sat2 = self.sat3 = False
        for n in ("s_max_move", "s_max_slide", "s_max_lift"):
            self.register_variable(Real(n, causality=PAR, variability=Fmi2Variability.fixed))
        self.register_variable(Integer("mode", causality=IN, variability=Fmi2Variability.discrete))
        for n in ("alpha", "knob", "q1", "q2", "q3", "qd1", "qd2", "qd3", "tau1", "tau2", "tau3"):
            self.register_variable(Real(n, causality=IN))
        for n in ("sat1", "sat2", "sat3"):
            self.register_variable(Boolean(n, causality=IN, variability=Fmi2Variability.discrete))
        for n in ("qd_ref1", "qd_ref2", "qd_ref3", "s", "s_dot", "x_ref", "y_ref", "theta_ref"):
            if n != OMIT:
                self.register_variable(Real(n, causality=OUT, initial=Fmi2Initial.exact))
        self.register_variable(Integer("lead", causality=OUT, variability=Fmi2Variability.discrete,
                                       initial=Fmi2Initial.exact))

    def do_step(self, t, h):
        if t + h > FAIL_AT + 1e-12:
            raise RuntimeError(MESSAGE)
        return True
'''

#: A joystick that plays its own Lift stick (no 'scenario' parameter) and raises from FAIL_AT [s] on.
JOYSTICK = '''
from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real

FAIL_AT, MESSAGE = {fail_at!r}, {message!r}


class {name}(Fmi2Slave):
    description = "a Lift stick of its own"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.mode, self.alpha, self.knob = 3, 0.0, 1.0
        self.x = self.y = self.theta = 0.0
        self.register_variable(Integer("mode", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete, initial=Fmi2Initial.exact))
        for n in ("alpha", "knob"):
            self.register_variable(Real(n, causality=Fmi2Causality.output, initial=Fmi2Initial.exact))
        for n in ("x", "y", "theta"):
            self.register_variable(Real(n, causality=Fmi2Causality.input))

    def do_step(self, t, h):
        if t + h > FAIL_AT + 1e-12:
            raise RuntimeError(MESSAGE)
        self.alpha = min(1.0, (t + h) / 0.2)
        return True
'''

NEVER = 1e9
CONTROLLER_MESSAGE = "gain table lookup failed: XYZZY-17"
JOYSTICK_MESSAGE = "stick cable unplugged: PLUGH-23"


def build(tmp: Path, source: str, name: str, **fields) -> Path:
    """``source`` formatted with ``name`` and ``fields``, built by pythonfmu's FmuBuilder in a child
    process, as `pythonfmu build -f script.py` does."""
    folder = tmp / name
    folder.mkdir()
    script = folder / f"{name.lower()}.py"
    script.write_text(textwrap.dedent(source.format(name=name, **fields)))
    code = "import sys; from pythonfmu import FmuBuilder; FmuBuilder.build_FMU(sys.argv[1], dest=sys.argv[2])"
    p = subprocess.run([sys.executable, "-c", code, str(script), str(tmp)], capture_output=True, text=True,
                       cwd=folder)
    assert p.returncode == 0, p.stdout + p.stderr
    return tmp / f"{name}.fmu"


@pytest.fixture(scope="module")
def plain(tmp_path_factory) -> dict[str, Path]:
    tmp = tmp_path_factory.mktemp("plain")
    return {
        "zero": build(tmp, CONTROLLER, "ZeroController", fail_at=NEVER, message="", omit=None),
        "raising": build(tmp, CONTROLLER, "RaisingController", fail_at=0.05, message=CONTROLLER_MESSAGE, omit=None),
        "no_qd_ref3": build(tmp, CONTROLLER, "HalfController", fail_at=NEVER, message="", omit="qd_ref3"),
        "joystick": build(tmp, JOYSTICK, "PlainJoystick", fail_at=0.1, message=JOYSTICK_MESSAGE),
    }


def wallmo_cli(*args):
    return subprocess.run([sys.executable, "-m", "wallmo", *map(str, args)], capture_output=True, text=True,
                          timeout=600)


#: The controller's connectors that carry a unit in the SSD (all but mode, sat1-3 and lead).
UNIT_CONNECTORS = 19


def test_units_not_declared_are_warnings_unless_strict(built, plain):
    fmu, ssp = plain["zero"], built["ssp"]
    p = wallmo_cli("check", ssp, "--fmu", f"controller={fmu}")
    assert p.returncode == 0, p.stdout + p.stderr
    warned = [line for line in p.stdout.splitlines() if line.startswith("warning: ")]
    assert len(warned) == UNIT_CONNECTORS and "None" not in p.stdout
    assert f"warning: {fmu}: connector controller.q2: unit not declared (the SSD's is m)" in warned
    assert p.stdout.splitlines()[-1].startswith(f"{fmu}: 0 problem(s) as the controller in scenario install, "
                                                f"{UNIT_CONNECTORS} warning(s)")
    p = wallmo_cli("check", ssp, "--fmu", f"controller={fmu}", "--strict")
    assert p.returncode == 1
    assert p.stdout.splitlines()[-1] == f"{fmu}: {UNIT_CONNECTORS} problem(s) as the controller in scenario install"
    with pytest.warns(UserWarning, match="unit not declared") as caught:
        assert wallmo.check_fmu("controller", fmu, ssp=ssp) == []
    assert len(caught) == UNIT_CONNECTORS
    assert len(wallmo.check_fmu("controller", fmu, ssp=ssp, strict=True)) == UNIT_CONNECTORS


def test_add_units_gives_a_plain_candidate_the_ssds_units(built, plain, tmp_path):
    fmu, ssp = plain["zero"], built["ssp"]
    out = tmp_path / "Zero-with-units.fmu"
    p = wallmo_cli("fmu", "add-units", fmu, "--as", "controller", "--ssp", ssp, "-o", out)
    assert p.returncode == 0, p.stderr
    assert p.stdout.startswith(f"wrote {out}: units on {UNIT_CONNECTORS} connector(s) of the controller")
    assert validate_fmu(str(out)) == []
    p = wallmo_cli("check", ssp, "--fmu", f"controller={out}", "--strict")
    assert p.returncode == 0 and "warning" not in p.stdout, p.stdout
    with zipfile.ZipFile(fmu) as a, zipfile.ZipFile(out) as b:          # only modelDescription.xml differs
        assert [i.filename for i in a.infolist()] == [i.filename for i in b.infolist()]
        assert [n for n in a.namelist() if a.read(n) != b.read(n)] == ["modelDescription.xml"]
    # the default: a new file beside the FMU; the FMU itself only when asked
    copy = tmp_path / "Mine.fmu"
    copy.write_bytes(fmu.read_bytes())
    assert wallmo_cli("fmu", "add-units", copy, "--as", "controller", "--ssp", ssp).returncode == 0
    assert (tmp_path / "Mine-units.fmu").is_file() and copy.read_bytes() == fmu.read_bytes()
    p = wallmo_cli("fmu", "add-units", copy, "--as", "controller", "--ssp", ssp, "-o", copy)
    assert p.returncode == 1 and "use --in-place" in p.stderr and copy.read_bytes() == fmu.read_bytes()
    assert wallmo_cli("fmu", "add-units", copy, "--as", "controller", "--ssp", ssp, "--in-place").returncode == 0
    assert wallmo.check_fmu("controller", copy, ssp=ssp, strict=True) == []
    p = wallmo_cli("fmu", "add-units", copy, "--as", "arm", "--ssp", ssp)
    assert p.returncode == 1 and "no component 'arm'" in p.stderr
    p = wallmo_cli("fmu", "add-units", copy, "--as", "controller", "--ssp", ssp, "-o", tmp_path / "no" / "x.fmu")
    assert p.returncode == 1 and p.stderr == f"wallmo: error: cannot write {tmp_path / 'no' / 'x.fmu'}: " \
                                             "No such file or directory\n"


def test_a_missing_output_is_an_interface_problem(built, plain, tmp_path):
    fmu, ssp = plain["no_qd_ref3"], built["ssp"]
    line = f"{fmu}: connector controller.qd_ref3: no such output in {fmu.name}"
    with pytest.warns(UserWarning):
        assert wallmo.check_fmu("controller", fmu, ssp=ssp) == [line]
    p = wallmo_cli("check", ssp, "--fmu", f"controller={fmu}")
    assert p.returncode == 1 and line in p.stdout.splitlines()
    with pytest.raises(wallmo.RunError, match="^" + re.escape(line) + "$"):
        wallmo.run("lift", ssp=ssp, fmus={"controller": fmu})
    p = wallmo_cli("run", "lift", "--ssp", ssp, "--fmu", f"controller={fmu}", "--out", tmp_path / "o")
    assert p.returncode == 1 and p.stderr == f"wallmo: error: {line}\n"


def test_accept_reports_a_missing_output_as_an_interface_problem(built, plain, tmp_path):
    fmu = plain["no_qd_ref3"]
    p = wallmo_cli("accept", "--ssp", built["ssp"], "--fmu", f"controller={fmu}", "--out", tmp_path,
                   "-k", "interface or startup-hold")
    assert p.returncode == 1
    summary = (tmp_path / "summary.md").read_text()
    assert "crashed" not in summary and "KeyError" not in summary, summary
    assert summary.count("connector controller.qd_ref3: no such output") == 2, summary


def test_a_controller_of_its_own_is_named_by_its_model_name(built, plain, tmp_path):
    fmu, ssp = plain["zero"], built["ssp"]
    r = wallmo.run("lift", ssp=ssp, fmus={"controller": fmu})
    assert r.strategy == "ZeroController" and r.provenance["strategies"] == ["ZeroController"]
    assert r.data["y"][-1] == pytest.approx(r.data["y"][0], abs=1e-3)          # it never moves the panel
    p = wallmo_cli("run", "lift", "--ssp", ssp, "--fmu", f"controller={fmu}", "--out", tmp_path)
    assert p.returncode == 0, p.stderr
    lines = p.stdout.splitlines()
    assert lines[0].startswith("lift: ZeroController, step 0.001 s")
    assert lines[1].split() == ["ZeroController"] and not any(s in p.stdout for s in ("nominal", "robust"))
    doc = json.loads((tmp_path / "summary.json").read_text())
    assert set(doc) == {"ZeroController", "provenance"} and doc["provenance"]["strategies"] == ["ZeroController"]


def test_compare_refuses_a_controller_without_a_strategy(built, plain, tmp_path):
    fmu, ssp = plain["zero"], built["ssp"]
    p = wallmo_cli("compare", "lift", "--ssp", ssp, "--fmu", f"controller={fmu}", "--out", tmp_path / "o")
    assert p.returncode == 1 and p.stderr.count("\n") == 1
    assert "has no 'strategy' parameter (it runs its own law)" in p.stderr
    assert not (tmp_path / "o").exists()
    with pytest.raises(wallmo.RunError, match="no 'strategy' parameter"):
        wallmo.compare("lift", ssp=ssp, fmus={"controller": fmu})


def test_a_parameter_that_reaches_no_component_is_refused(built, plain, tmp_path):
    fmu, ssp = plain["joystick"], built["ssp"]
    why = "alpha = 0.3 reaches no component: it shapes the stick, and the joystick"
    p = wallmo_cli("run", "lift", "--ssp", ssp, "--fmu", f"joystick={fmu}", "--set", "alpha=0.3",
                   "--out", tmp_path / "o")
    assert p.returncode == 1 and why in p.stderr and p.stderr.count("\n") == 1, p.stderr
    assert not (tmp_path / "o").exists()
    with pytest.raises(wallmo.RunError, match=why) as e:
        wallmo.run("lift", ssp=ssp, fmus={"joystick": fmu}, alpha=0.3)
    assert not isinstance(e.value, wallmo.RunFailed)
    p = wallmo_cli("check", ssp, "--fmu", f"joystick={fmu}", "--scenario", "lift", "--set", "alpha=0.3")
    assert p.returncode == 1 and f"{fmu}: parameter {why}" in p.stdout, p.stdout
    # a parameter that reaches the plant goes: the run starts (and the joystick fails at 0.1 s)
    with pytest.raises(wallmo.RunFailed):
        wallmo.run("lift", ssp=ssp, fmus={"joystick": fmu}, payload=120.0)


@pytest.mark.parametrize("component, key, message, steps", [
    ("controller", "raising", CONTROLLER_MESSAGE, 50), ("joystick", "joystick", JOYSTICK_MESSAGE, 100)])
def test_a_candidates_own_exception_reaches_the_user(built, plain, tmp_path, component, key, message, steps):
    fmu, ssp = plain[key], built["ssp"]
    with pytest.raises(wallmo.RunFailed) as e:
        wallmo.run("lift", ssp=ssp, fmus={component: fmu})
    assert str(e.value).startswith(f"{component}: RuntimeError('{message}') (raised in doStep); "
                                   f"stopped at t = {steps / 1000:g} s, after {steps} of 250 steps")
    assert "status 4" in e.value.detail
    p = wallmo_cli("run", "lift", "--ssp", ssp, "--fmu", f"{component}={fmu}", "--out", tmp_path)
    assert p.returncode == 1 and p.stderr.count("\n") == 1 and message in p.stderr, p.stderr
    prov = json.loads((tmp_path / "summary.json").read_text())["provenance"]
    assert message in prov["error"]
    assert prov["components"][component]["file"] == str(fmu)
    assert prov["parameters"]["payload"] == 90.0 and prov["parameters"]["stop_time"] == 0.25
    assert prov["strategies"] == (["RaisingController"] if component == "controller" else ["nominal"])
    assert prov["ssp"] == {"file": Path(ssp).name, "sha256": hashlib.sha256(Path(ssp).read_bytes()).hexdigest()}
    assert prov["components"][component]["sha256"] == hashlib.sha256(fmu.read_bytes()).hexdigest()


def test_check_with_a_scenario_checks_the_values_its_run_sets(built, tmp_path):
    """A controller whose s_max_lift admits at most 1 m/s fits install (0.05 m/s) but not lift (3 m/s):
    `check --scenario lift` says so, with the line `run lift` refuses it with."""
    from tests.candidates import edited_copy, variable

    fmu = edited_copy(built["WallMoController"], tmp_path / "Slow.fmu",
                      lambda r: variable(r, "s_max_lift")[0].set("max", "1"))
    ssp = built["ssp"]
    assert wallmo_cli("check", ssp, "--fmu", f"controller={fmu}").returncode == 0
    p = wallmo_cli("check", ssp, "--fmu", f"controller={fmu}", "--scenario", "lift")
    assert p.returncode == 1
    line = f"{fmu}: parameter s_max_lift = 3 is outside controller.s_max_lift's range [0, 1]"
    assert p.stdout.splitlines()[1:] == [line, f"{fmu}: 1 problem(s) as the controller in scenario lift"]
    run = wallmo_cli("run", "lift", "--ssp", ssp, "--fmu", f"controller={fmu}", "--out", tmp_path / "o")
    assert run.returncode == 1 and run.stderr == f"wallmo: error: {line}\n"
    assert wallmo.check_fmu("controller", fmu, ssp=ssp, scenario="lift") == [line]
    p = wallmo_cli("check", ssp, "--fmu", f"controller={fmu}", "--scenario", "lift", "--set", "s_max=0.5")
    assert p.returncode == 0, p.stdout


def test_check_reports_what_fmpy_validate_rejects(built, tmp_path):
    from lxml import etree

    from tests.candidates import edited_copy

    def undefined_unit(root):
        sv = etree.SubElement(root.find("ModelVariables"), "ScalarVariable", name="odometer",
                              valueReference="99999", causality="local")
        etree.SubElement(sv, "Real", unit="furlong")

    fmu = edited_copy(built["WallMoController"], tmp_path / "Furlong.fmu", undefined_unit)
    problems = validate_fmu(str(fmu))
    assert len(problems) == 1 and 'The unit "furlong"' in problems[0]
    p = wallmo_cli("check", built["ssp"], "--fmu", f"controller={fmu}")
    assert p.returncode == 1
    assert f"{fmu}: fmpy validate: {problems[0]}" in p.stdout.splitlines()
    assert wallmo.check_fmu("controller", fmu, ssp=built["ssp"]) == [f"{fmu}: fmpy validate: {problems[0]}"]


def test_a_candidates_own_exception_reaches_the_user_under_libcosim(built, plain):
    with pytest.raises(wallmo.RunFailed) as e:
        wallmo.run("lift", master="libcosim", ssp=built["ssp"], fmus={"controller": plain["raising"]})
    assert str(e.value).startswith(f"controller: RuntimeError('{CONTROLLER_MESSAGE}') (raised in doStep); stopped")
    assert e.value.result.provenance["strategies"] == ["RaisingController"]
    assert e.value.result.provenance["components"]["controller"]["file"] == str(plain["raising"])
    # the failed run's execution is destroyed in the run, not later by the garbage collector
    # (the exception's traceback still holds the run's frames: it crashed the process there)
    gc.collect()
    assert not [o for o in gc.get_objects() if type(o).__name__ == "CosimExecution"]


def test_after_a_run_with_a_candidate_fmpys_own_logger_prints_again(built, plain, tmp_path, capfd):
    """The run gives the candidate a logger through fmpy's native proxy, which holds one logger
    for the whole process: afterwards an FMU with fmpy's default callbacks logs to stdout again
    (our joystick's front end says which Python it runs in), not into the finished run's list."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    for _ in range(2):          # each run hands the proxy back: the second too
        with pytest.raises(wallmo.RunFailed):
            wallmo.run("lift", ssp=built["ssp"], fmus={"controller": plain["raising"]})
    capfd.readouterr()
    md = read_model_description(str(built["WallMoJoystick"]))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(built["WallMoJoystick"]), str(tmp_path / "j")),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="joystick")
    fmu.instantiate(loggingOn=True)
    fmu.freeInstance()
    assert "running in the CPython" in capfd.readouterr().out
