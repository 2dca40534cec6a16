"""FMUs a user might bring, made by the tests: edited copies of ours and pythonfmu slaves of their own.

The slaves here import nothing of the FMUs' bundle.  A slave built without our FMI front end
(pythonfmu's library alone) only runs inside a Python host, as fmpy and libcosimpy are; one
built ``front_end=True`` gets the front end, so a logged error is fmi2Error.  Their
modelDescription.xml is completed by the build's post-processing (wallmo.system.fmu_build) from the units and ranges of
the FMU whose place they take.
"""
from __future__ import annotations

import subprocess
import sys
import tempfile
import textwrap
import uuid
from pathlib import Path
from typing import Callable, NamedTuple, Optional

from fmpy import read_model_description

from wallmo.system.fmu_build import fmi_status
from wallmo.system.fmu_build import FMI_STATUS_SRC, postprocess_model_description
from wallmo.system.ssp.format import read_zip, write_zip


class TableVar(NamedTuple):
    """A variable as the build's post-processing reads it."""

    name: str
    type: str
    causality: str
    description: str
    unit: Optional[str] = None
    min: Optional[float] = None
    max: Optional[float] = None


def edited_copy(fmu: Path, dest: Path, edit: Callable[[object], None]) -> Path:
    """A copy of ``fmu`` whose modelDescription.xml root element ``edit`` changed in place."""
    from lxml import etree

    entries = read_zip(fmu)
    root = etree.fromstring(entries["modelDescription.xml"])
    edit(root)
    entries["modelDescription.xml"] = etree.tostring(root, xml_declaration=True, encoding="UTF-8")
    write_zip(dest, entries)
    return dest


def variable(root, name: str):
    sv = root.find(f"ModelVariables/ScalarVariable[@name='{name}']")
    assert sv is not None, name
    return sv


def renamed_copy(fmu: Path, dest: Path, identifier: str) -> Path:
    """``fmu`` under another model name, model identifier (binaries renamed to match) and GUID."""
    from lxml import etree

    entries = read_zip(fmu)
    root = etree.fromstring(entries["modelDescription.xml"])
    old = root.find("CoSimulation").get("modelIdentifier")
    root.set("modelName", identifier)
    root.set("guid", str(uuid.uuid5(uuid.NAMESPACE_URL, f"urn:test:{identifier}")))
    root.find("CoSimulation").set("modelIdentifier", identifier)
    entries["modelDescription.xml"] = etree.tostring(root, xml_declaration=True, encoding="UTF-8")
    for name in list(entries):
        folder, _, base = name.rpartition("/")
        if folder.startswith("binaries/") and base.startswith(old):
            entries[f"{folder}/{identifier}{base[len(old):]}"] = entries.pop(name)
    write_zip(dest, entries)
    return dest


def build_slave(source: str, class_name: str, like: Path, dest: Path, front_end: bool = False) -> Path:
    """Build the pythonfmu slave ``source`` (class ``class_name``) into ``dest``; units, ranges and
    descriptions of its variables are taken from the FMU ``like`` where it has the same names."""
    with tempfile.TemporaryDirectory(prefix="wallmo_candidate_") as tmp:
        tmp = Path(tmp)
        script = tmp / f"{class_name.lower()}.py"
        script.write_text(textwrap.dedent(source))
        raw = tmp / "raw.fmu"
        # our front end wraps pythonfmu's FMU state functions: it needs them declared
        state = ", canGetAndSetFMUstate=True, canSerializeFMUstate=True" if front_end else ""
        code = f"import sys; from pythonfmu import FmuBuilder; FmuBuilder.build_FMU(sys.argv[1], dest=sys.argv[2]{state})"
        proc = subprocess.run([sys.executable, "-c", code, str(script), str(raw)], cwd=tmp,
                              capture_output=True, text=True)
        assert proc.returncode == 0 and raw.is_file(), proc.stdout + proc.stderr
        entries = {k: v for k, v in read_zip(raw).items() if "__pycache__" not in k}
        mine = read_model_description(str(raw), validate=False).modelVariables
    ours = {v.name: v for v in read_model_description(str(like)).modelVariables}
    table = tuple(TableVar(v.name, v.type, v.causality, v.description or "",
                                         ours[v.name].unit if v.name in ours else ("s" if v.type == "Real" else None),
                                         _num(ours[v.name].min) if v.name in ours else None,
                                         _num(ours[v.name].max) if v.name in ours else None)
                  for v in mine)
    entries["modelDescription.xml"] = postprocess_model_description(
        entries["modelDescription.xml"], str(uuid.uuid5(uuid.NAMESPACE_URL, f"urn:test:{class_name}")), table)
    if front_end:
        # the front end checks value references against the final modelDescription.xml
        entries = fmi_status.wrap_binaries(entries, class_name, fmi_status.compile_library(
            FMI_STATUS_SRC, entries["modelDescription.xml"]), fmi_status.build_python_library())
    write_zip(dest, entries)
    return dest


def _num(v):
    return None if v is None else float(v)


#: A controller of its own: the nominal law (path speed = alpha * knob * s_max) and the
#: operational-space P law, without a workspace guard and without the start-up rule that
#: waits for a valid plant state (it only skips its first step).  It uses the host's
#: wallmo for kinematics: it runs inside the Python host.
PLAIN_CONTROLLER = '''
from pythonfmu import Boolean, Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real

from wallmo.robot.kinematics import forward, solve_jacobian
from wallmo.robot.params import DEFAULT
from wallmo.control.primitives import BY_MODE

IN, OUT, PAR = Fmi2Causality.input, Fmi2Causality.output, Fmi2Causality.parameter


class PlainController(Fmi2Slave):
    author = "a wallmo user"
    description = "Nominal joystick law without workspace guard or plant-state check"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.strategy = 0
        self.s_max_move, self.s_max_slide, self.s_max_lift = 0.1, 0.1, 0.05
        self.mode, self.alpha, self.knob = 0, 0.0, 0.0
        for n in ("q", "qd", "tau", "qd_ref"):
            for i in (1, 2, 3):
                setattr(self, f"{n}{i}", 0.0)
        for i in (1, 2, 3):
            setattr(self, f"sat{i}", False)
        self.s = self.s_dot = self.x_ref = self.y_ref = self.theta_ref = 0.0
        self.lead = 0
        self._steps, self._latched, self._xe0 = 0, None, None
        fixed, disc = Fmi2Variability.fixed, Fmi2Variability.discrete
        self.register_variable(Integer("strategy", causality=PAR, variability=fixed))
        for n in ("s_max_move", "s_max_slide", "s_max_lift"):
            self.register_variable(Real(n, causality=PAR, variability=fixed))
        self.register_variable(Integer("mode", causality=IN, variability=disc))
        for n in ("alpha", "knob", "q1", "q2", "q3", "qd1", "qd2", "qd3", "tau1", "tau2", "tau3"):
            self.register_variable(Real(n, causality=IN))
        for i in (1, 2, 3):
            self.register_variable(Boolean(f"sat{i}", causality=IN, variability=disc))
        for n in ("qd_ref1", "qd_ref2", "qd_ref3", "s", "s_dot", "x_ref", "y_ref", "theta_ref"):
            self.register_variable(Real(n, causality=OUT, initial=Fmi2Initial.exact))
        self.register_variable(Integer("lead", causality=OUT, variability=disc, initial=Fmi2Initial.exact))

    def do_step(self, t, h):
        self._steps += 1
        if self._steps == 1:
            return True
        q = (self.q1, self.q2, self.q3)
        pose = forward(q, DEFAULT)
        mode = int(self.mode)
        if mode != self._latched:
            self._latched, self._xe0, self.s = mode, pose, 0.0
        prim = BY_MODE.get(mode)
        if prim is None:
            x_ref, xd = self._xe0, (0.0, 0.0, 0.0)
            self.s_dot = 0.0
        else:
            s_max = (self.s_max_move, self.s_max_slide, self.s_max_lift)[mode - 1]
            self.s_dot = self.alpha * self.knob * s_max
            self.s += self.s_dot * h
            x_ref = prim.pose(self.s, self._xe0, DEFAULT)
            xd = tuple(c * self.s_dot for c in prim.tangent(self.s, self._xe0, DEFAULT))
        self.x_ref, self.y_ref, self.theta_ref = x_ref
        v = tuple(xd[k] + DEFAULT.kp_os[k] * (x_ref[k] - pose[k]) for k in range(3))
        self.qd_ref1, self.qd_ref2, self.qd_ref3 = (float(x) for x in solve_jacobian(q, v, DEFAULT))
        return True
'''

#: A joystick that plays the lift's stick (mode 3, alpha 0 -> 1 over 0.2 s) and, from ``fail_at``
#: [s] on, logs an error in every step (with the FMI front end: fmi2Error).
FAILING_JOYSTICK = '''
from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Status


class FailingJoystick(Fmi2Slave):
    author = "a wallmo user"
    description = "Lift stick that fails part way"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.scenario = 1
        self.fail_at = 0.1
        self.mode, self.alpha, self.knob = 3, 0.0, 1.0
        self.register_variable(Integer("scenario", causality=Fmi2Causality.parameter,
                                       variability=Fmi2Variability.fixed))
        self.register_variable(Real("fail_at", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed))
        self.register_variable(Integer("mode", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete, initial=Fmi2Initial.exact))
        self.register_variable(Real("alpha", causality=Fmi2Causality.output, initial=Fmi2Initial.exact))
        self.register_variable(Real("knob", causality=Fmi2Causality.output, initial=Fmi2Initial.exact))
        # the SSP wires the panel pose into the joystick (for an operator in the loop); this stick ignores it
        self.x, self.y, self.theta = 0.0, 0.0, 0.0
        for n in ("x", "y", "theta"):
            self.register_variable(Real(n, causality=Fmi2Causality.input))

    def do_step(self, t, h):
        if t + h > self.fail_at + 1e-12:
            self.log(f"stick lost at t = {t:g} s", status=Fmi2Status.error)
            return True
        self.alpha = min(1.0, (t + h) / 0.2)
        return True
'''
