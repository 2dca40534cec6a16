"""`wallmo accept` with candidates a new user writes: plain pythonfmu slaves, built here with
pythonfmu's FmuBuilder and nothing of wallmo's.

pythonfmu 0.7.0 cannot declare units; until `wallmo check` takes a unit that is not declared
for a warning, a candidate with no units does not fit the interface, so these candidates get the
SSD's units the way a user can add them by hand: written into their modelDescription.xml
(:func:`declare_units`, plain zipfile and xml).
"""
from __future__ import annotations

import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import pytest

from tests.system.test_accept import accept
from wallmo.acceptance.cases import CASES, RunCase

#: The controller's connectors as the SSD wires them (a user reads them off `wallmo check`).
HEADER = '''
from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real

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
        for n in {outputs}:
            self.register_variable(Real(n, causality=OUT))
        self.register_variable(Integer("lead", causality=OUT, variability=Fmi2Variability.discrete))
'''
ALL_OUTPUTS = ("qd_ref1", "qd_ref2", "qd_ref3", "s", "s_dot", "x_ref", "y_ref", "theta_ref")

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
#: Naive: joint 2's speed straight from the stick in Lift (q2 up), its reference outputs left at 0.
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


def declare_units(fmu: Path, like: Path) -> Path:
    """``fmu`` with the unit of each Real variable that the FMU ``like`` (ours) declares, by hand."""
    with zipfile.ZipFile(like) as z:
        ours = ET.fromstring(z.read("modelDescription.xml"))
    units = {sv.get("name"): sv.find("Real").get("unit") for sv in ours.iter("ScalarVariable")
             if sv.find("Real") is not None and sv.find("Real").get("unit")}
    with zipfile.ZipFile(fmu) as z:
        entries = {n: z.read(n) for n in z.namelist()}
    root = ET.fromstring(entries["modelDescription.xml"])
    defs = root.find("UnitDefinitions")
    if defs is None:
        defs = ET.Element("UnitDefinitions")
        root.insert(0, defs)
    for u in sorted(set(units.values())):
        ET.SubElement(defs, "Unit", name=u)
    for sv in root.iter("ScalarVariable"):
        if sv.find("Real") is not None and sv.get("name") in units:
            sv.find("Real").set("unit", units[sv.get("name")])
    entries["modelDescription.xml"] = ET.tostring(root, xml_declaration=True, encoding="UTF-8")
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as z:
        for n, data in entries.items():
            z.writestr(n, data)
    return fmu


@pytest.fixture(scope="module")
def plain(built, tmp_path_factory) -> dict[str, Path]:
    tmp = tmp_path_factory.mktemp("plain")
    ours = built["WallMoController"]
    return {"still": declare_units(build(tmp, "StillController", STILL), ours),
            "wrong_way": declare_units(build(tmp, "WrongWayController", WRONG_WAY), ours),
            "naive": declare_units(build(tmp, "NaiveController", NAIVE), ours)}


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
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real


class RaisingJoystick(Fmi2Slave):
    description = "a user's joystick"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.scenario = 1
        self.mode, self.alpha, self.knob = 3, 0.0, 1.0
        self.x = self.y = self.theta = 0.0
        self.register_variable(Integer("scenario", causality=Fmi2Causality.parameter,
                                       variability=Fmi2Variability.fixed))
        self.register_variable(Integer("mode", causality=Fmi2Causality.output, variability=Fmi2Variability.discrete))
        for n in ("alpha", "knob"):
            self.register_variable(Real(n, causality=Fmi2Causality.output))
        for n in ("x", "y", "theta"):
            self.register_variable(Real(n, causality=Fmi2Causality.input))

    def do_step(self, t, h):
        if t + h > 0.1:
            raise RuntimeError(f"stick cable unplugged at t = {t:.3f} s")
        self.alpha = min(1.0, (t + h) / 0.02)
        return True
'''


def test_a_naive_controller_is_judged_on_the_panel(built, plain, tmp_path):
    """Joint 2 straight from the stick, its reference outputs left at 0: the verdicts are the
    panel's (millimetres off the Lift's path, a share of the distance asked), not its x_ref's
    distance from the origin; NaN from the stick is handed on."""
    p, got = accept(tmp_path, "--ssp", built["ssp"], "--fmu", f"controller={plain['naive']}",
                    "-k", "interface or lift+3-130kg or lift-3-130kg or bad-inputs-controller")
    assert p.returncode == 1
    assert got["interface"].outcome == "passed"
    for c in ("lift+3-130kg", "lift-3-130kg"):
        assert got[c].outcome == "failed" and "path error" in got[c].message
        err = float(got[c].message.split("path error ")[1].split(" mm")[0])
        assert 1.5 < err < 100, got[c].message           # the panel's, not 1.7e3 mm from x_ref = 0
    assert "travelled 120 mm along the path of the 300 mm" in got["lift+3-130kg"].message
    assert "hands on qd_ref2 = nan" in got["bad-inputs-controller"].message


@pytest.fixture(scope="module")
def raising_joystick(built, tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("joystick")
    (tmp / "raisingjoystick.py").write_text(RAISING_JOYSTICK)
    code = "import sys; from pythonfmu import FmuBuilder; FmuBuilder.build_FMU(sys.argv[1], dest=sys.argv[2])"
    p = subprocess.run([sys.executable, "-c", code, str(tmp / "raisingjoystick.py"), str(tmp)],
                       capture_output=True, text=True, cwd=tmp)
    assert p.returncode == 0, p.stdout + p.stderr
    return declare_units(tmp / "RaisingJoystick.fmu", built["WallMoJoystick"])


def test_a_joystick_of_its_own_is_probed_and_its_failure_shown(built, raising_joystick, tmp_path):
    """--quick with a joystick candidate probes that joystick; its raise mid-run fails the runs
    with the status and time (it ignores the panel pose it is given, so a NaN pose changes
    nothing it hands on: it copes)."""
    p, got = accept(tmp_path, "--ssp", built["ssp"], "--fmu", f"joystick={raising_joystick}", "--quick")
    assert p.returncode == 1
    assert set(got) == {"interface", "install", "lift+3-130kg", "startup-hold", "bad-inputs-controller",
                        "bad-inputs-joystick"}
    assert got["bad-inputs-joystick"].outcome == "passed"
    for c in ("install", "lift+3-130kg"):
        assert got[c].outcome == "failed"
        assert "the run failed: joystick: " in got[c].message
        assert "fatal" in got[c].message and "t = 0.099 s" in got[c].message
