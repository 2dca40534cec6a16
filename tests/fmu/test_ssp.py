"""The SSP: valid SSD, consistent connections, typed parameter sets, runs under fmpy and libcosim."""
from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.ssp.simulation import set_value, simulate_ssp
from fmpy.ssp.ssd import read_ssv as fmpy_read_ssv
from lxml import etree

from wallmo.system import fmu_build
import wallmo
from wallmo.system.ssp import format as ssp_module
from wallmo.system.ssp.format import component_bindings, parameter_set_entries, validate_ssv

NS = ssp_module.NS


def test_ssp_sources_are_up_to_date():
    """ssp/ holds exactly what build_fmus generates (run `python build_fmus.py` after a change)."""
    generated = fmu_build.ssp_sources()
    on_disk = {p.name: p.read_bytes() for p in fmu_build.SSP_SRC.iterdir() if p.is_file()}
    assert on_disk == generated


def test_ssd_and_ssv_validate_against_fmpys_xsd():
    ssd = (fmu_build.SSP_SRC / "SystemStructure.ssd").read_bytes()
    assert ssp_module.validate_ssd(ssd) == []
    for name in fmu_build.SSV_SCENARIOS:
        assert validate_ssv((fmu_build.SSP_SRC / f"{name}.ssv").read_bytes()) == []
        fmpy_read_ssv(str(fmu_build.SSP_SRC / f"{name}.ssv"), validate=True)
    inline = etree.fromstring(ssd).findall(".//ssd:ParameterBinding/ssd:ParameterValues/ssv:ParameterSet", NS)
    assert len(inline) == 3
    for ps in inline:
        assert validate_ssv(etree.tostring(ps)) == []


def test_component_bindings_hold_the_install_scenario():
    """libcosim applies component-level bindings (and ignores system-level ones): each component
    binds its share of the install values, under its own variable names; no system binding."""
    root = etree.parse(str(fmu_build.SSP_SRC / "SystemStructure.ssd")).getroot()
    assert root.find("ssd:System/ssd:ParameterBindings", NS) is None
    got = {}
    for comp, _, ps in component_bindings(root):
        got.update({f"{comp}.{name}": (kind, text) for name, kind, text, _ in parameter_set_entries(ps)})
    want = {k: ssp_module._ssv_value_element(v) for k, v in ssp_module.scenario_values("install").items()}
    assert got == want


def test_osp_annotation_is_where_libcosim_reads_it():
    root = etree.parse(str(fmu_build.SSP_SRC / "SystemStructure.ssd")).getroot()
    algo = root.findall("ssd:DefaultExperiment/ssd:Annotations/ssc:Annotation[@type='com.opensimulationplatform']"
                        "/osp:Algorithm/osp:FixedStepAlgorithm", NS)
    assert len(algo) == 1 and float(algo[0].get("baseStepSize")) == 0.001


def test_every_signal_is_connected_and_every_output_recorded():
    root = etree.parse(str(fmu_build.SSP_SRC / "SystemStructure.ssd")).getroot()
    conns = {(c.get("startElement"), c.get("startConnector"), c.get("endElement"), c.get("endConnector"))
             for c in root.iterfind(".//ssd:Connection", NS)}
    want = {("joystick", n, "controller", n) for n in ("mode", "alpha", "knob")}
    want |= {("plant", f"{s}{i}", "controller", f"{s}{i}") for s in ("q", "qd", "tau", "sat") for i in (1, 2, 3)}
    want |= {("controller", f"qd_ref{i}", "plant", f"qd_ref{i}") for i in (1, 2, 3)}
    want |= {("plant", n, "joystick", n) for n in ("x", "y", "theta")}     # the operator watches
    assert conns == want
    connectors = {(c.getparent().getparent().get("name"), c.get("name"))
                  for c in root.iterfind(".//ssd:Component/ssd:Connectors/ssd:Connector", NS)}
    for comp, model in ssp_module.COMPONENTS.items():
        for v in fmu_build.variables(model):
            if v.causality == "output":
                assert (comp, v.name) in connectors


def test_packed_ssp_is_consistent(built):
    assert ssp_module.check_ssp(built["ssp"]) == []
    names = set(zipfile.ZipFile(built["ssp"]).namelist())
    assert names == {"SystemStructure.ssd", *(f"resources/{m}.fmu" for m in fmu_build.SLAVES),
                     *(f"resources/{s}.ssv" for s in fmu_build.SSV_SCENARIOS)}


def _broken(ssp: Path, out: Path, entry: str, old: str, new: str) -> Path:
    """A copy of ``ssp`` with the first ``old`` in archive entry ``entry`` replaced by ``new``."""
    entries = ssp_module.read_zip(ssp)
    text = entries[entry].decode()
    assert old in text, (entry, old)
    entries[entry] = text.replace(old, new, 1).encode()
    ssp_module.write_zip(out, entries)
    return out


SSD = "SystemStructure.ssd"
#: The broken variants `wallmo check` must catch: (id, archive entry, old text, new text, message).
BROKEN = [
    ("dangling connection", SSD, 'startElement="joystick" startConnector="alpha"',
     'startElement="joystick" startConnector="alphaa"',
     "connection joystick.alphaa -> controller.alpha: joystick.alphaa is not a declared output connector"),
    ("type mismatch", SSD, 'startElement="joystick" startConnector="mode"',
     'startElement="plant" startConnector="q1"',
     "connection plant.q1 -> controller.mode: type mismatch, Real -> Integer"),
    ("unconnected input", SSD,
     '<ssd:Connection startElement="plant" startConnector="sat1" endElement="controller" endConnector="sat1"/>',
     "", "input controller.sat1 is fed by 0 connections and bound by no parameter set"),
    ("unknown parameter", SSD, '<ssv:Parameter name="payload">', '<ssv:Parameter name="payloadd">',
     "parameter payloadd: component plant (WallMoPlant) has no variable 'payloadd'"),
    ("unknown parameter in a scenario set", "resources/lift.ssv", 'name="plant.payload"',
     'name="plant.payloadd"', "resources/lift.ssv line 13: parameter plant.payloadd: component plant "
     "(WallMoPlant) has no variable 'payloadd'"),
    ("unit mismatch", SSD, 'startElement="plant" startConnector="q1" endElement="controller" endConnector="q1"',
     'startElement="plant" startConnector="q2" endElement="controller" endConnector="q1"',
     "connection plant.q2 -> controller.q1: unit mismatch, m -> rad"),
    ("connector type", SSD, '<ssd:Connector name="sat2" kind="input">\n            <ssc:Boolean/>',
     '<ssd:Connector name="sat2" kind="input">\n            <ssc:Real/>',
     "connector controller.sat2: SSD says input Real, FMU says input Boolean"),
    ("parameter type", SSD, '<ssv:Real value="90.0"/>', '<ssv:Integer value="90"/>',
     "parameter payload: the set gives a Integer, plant.payload is Real"),
    ("parameter range", "resources/lift.ssv", '<ssv:Real value="90.0"/>', '<ssv:Real value="200.0"/>',
     "parameter plant.payload = 200 is outside plant.payload's range [40, 130]"),
    ("ssv schema", "resources/move.ssv", "<ssv:Parameters>", '<ssv:Parameters bad="1">',
     "resources/move.ssv line 3: Element '{http://ssp-standard.org/SSP1/SystemStructureParameterValues}"
     "Parameters', attribute 'bad': The attribute 'bad' is not allowed."),
]


@pytest.mark.parametrize("what, entry, old, new, message", BROKEN, ids=[b[0] for b in BROKEN])
def test_check_ssp_reports_each_broken_variant_with_its_location(built, tmp_path, what, entry, old, new, message):
    ssp = _broken(built["ssp"], tmp_path / "bad.ssp", entry, old, new)
    problems = ssp_module.check_ssp(ssp)
    hits = [p for p in problems if message in p]
    assert hits, problems
    assert all(p.startswith((SSD, "resources/", "input ")) for p in problems)
    if entry == SSD and not message.startswith("input"):
        # the line of the edited text (for a parameter's value: its Parameter element, one above)
        line = 1 + ssp_module.read_zip(ssp)[SSD].decode().split(new, 1)[0].count("\n")
        assert any(p.startswith((f"{SSD} line {line}:", f"{SSD} line {line - 1}:")) for p in hits), (line, hits)


@pytest.mark.parametrize("what", ["dangling connection", "type mismatch", "unconnected input", "unknown parameter"])
def test_fmpy_runs_the_broken_variants_silently_or_fails_without_saying_where(built, tmp_path, what):
    """What `wallmo check` guards against (fmpy 0.3.32's SSP master, measured): a connection to a
    connector that does not exist fails with a bare KeyError naming no file or line; the other
    three run to the end without a word.  The type mismatch feeds q1 = 1.1 rad to the Integer
    mode (as Move); the unconnected input is wired to the source of the input before it; the
    unknown parameter is not applied (fmpy applies no SSD bindings at all)."""
    _, entry, old, new, _ = next(b for b in BROKEN if b[0] == what)
    ssp = _broken(built["ssp"], tmp_path / "bad.ssp", entry, old, new)
    values = ssp_module.scenario_values("lift")
    values["controller.strategy"] = 1
    ps = ssp_module.fmpy_parameter_set(values)
    if what == "dangling connection":
        with pytest.raises(KeyError, match="^'WallMo.joystick.alphaa'$"):
            simulate_ssp(str(ssp), stop_time=0.05, step_size=1e-3, parameter_set=ps)
        return
    bad = simulate_ssp(str(ssp), stop_time=0.05, step_size=1e-3, parameter_set=ps)
    good = simulate_ssp(str(built["ssp"]), stop_time=0.05, step_size=1e-3, parameter_set=ps)
    assert len(bad) == len(good) == 50
    if what == "type mismatch":
        assert not np.array_equal(bad["plant.y"], good["plant.y"])
    if what == "unconnected input":       # controller.sat1 carries plant.tau3, the source before it
        assert np.array_equal(bad["controller.sat1"], bad["plant.tau3"])
        assert not np.array_equal(bad["plant.y"], good["plant.y"])


@pytest.mark.parametrize("name", fmu_build.SSV_SCENARIOS)
def test_ssv_values_come_from_the_scenario(core, name):
    values = ssp_module.read_ssv(fmu_build.SSP_SRC / f"{name}.ssv")
    assert values == ssp_module.scenario_values(name)
    sc = core.operation.scenarios.get(name)
    assert (values["plant.q1_0"], values["plant.q2_0"], values["plant.q3_0"]) == sc.q0
    assert values["plant.payload"] == sc.payload
    assert (values["controller.s_max_move"], values["controller.s_max_slide"],
            values["controller.s_max_lift"]) == sc.s_max
    assert core.operation.scenarios.SCENARIO_IDS[values["joystick.scenario"]] == name
    assert type(values["joystick.scenario"]) is int and type(values["plant.payload"]) is float


def test_fmu_defaults_are_the_install_scenario(built):
    from fmpy import read_model_description

    starts = {}
    for comp, model in ssp_module.COMPONENTS.items():
        for v in read_model_description(str(built[model])).modelVariables:
            if v.causality == "parameter" and v.type != "String":
                starts[f"{comp}.{v.name}"] = (float if v.type == "Real" else int)(v.start)
    for key, value in ssp_module.scenario_values("install").items():
        assert starts[key] == value, key


def test_fmpy_parameter_set_keeps_types():
    class Fake:
        """Stands in for an fmpy component, recording what set_value sends."""
        def __init__(self):
            from types import SimpleNamespace as NS_
            self.sent = []
            self.variables = {n: NS_(type=t, valueReference=i) for i, (n, t) in
                              enumerate((("b", "Boolean"), ("i", "Integer"), ("r", "Real")))}
            self.fmu = NS_(setBoolean=lambda vr, v: self.sent.append(v[0]),
                           setInteger=lambda vr, v: self.sent.append(v[0]),
                           setReal=lambda vr, v: self.sent.append(v[0]))

    ps = ssp_module.fmpy_parameter_set({"c.b": False, "c.i": 3, "c.r": 0.5})
    fake = Fake()
    for p in ps.parameters:
        set_value(fake, p.name[2:], p.value)
    assert fake.sent == [False, 3, 0.5]
    with pytest.raises(ValueError, match="String"):
        ssp_module.fmpy_parameter_set({"joystick.profile_file": "x.csv"})


def test_install_runs_under_fmpy(built, core):
    sc = core.operation.scenarios.get("install")
    ps = ssp_module.fmpy_parameter_set(ssp_module.scenario_values("install"))
    res = simulate_ssp(str(built["ssp"]), stop_time=0.1, step_size=sc.step, parameter_set=ps)
    assert len(res) == 100
    for name in ("plant.x", "plant.y", "plant.theta", "plant.stop1", "controller.s", "controller.s_dot",
                 "controller.x_ref", "controller.y_ref", "controller.theta_ref", "controller.lead"):
        assert name in res.dtype.names
    assert res.dtype["plant.sat1"] == np.bool_ and res.dtype["controller.lead"] == np.int32
    q = np.column_stack([res["plant.q1"], res["plant.q2"], res["plant.q3"]])
    assert np.abs(q - np.array(sc.q0)).max() < 1e-9       # the stick is at rest until 0.25 s


@pytest.mark.parametrize("strategy", [0, 1])
def test_lift_under_fmpy_equals_the_reference_simulation(built, core, strategy):
    sc = core.operation.scenarios.get("lift")
    values = ssp_module.scenario_values("lift")
    values["controller.strategy"] = strategy
    res = simulate_ssp(str(built["ssp"]), stop_time=sc.stop_time, step_size=sc.step,
                       parameter_set=ssp_module.fmpy_parameter_set(values))
    ref = wallmo.simulate("lift", strategy=strategy)
    n = len(ref) - 1
    assert len(res) == n
    for f in ("q1", "q2", "q3", "x", "y", "theta"):
        # fmpy's row labelled t holds the values at t + h
        assert np.abs(res["plant." + f] - ref[f][1:]).max() < 1e-12, f
    assert np.array_equal(res["plant.sat1"], ref["sat1"][1:])


def test_embedded_profile_plays_in_a_bare_run(built, core, tmp_path):
    prof = core.operation.joystick.Profile.from_rows([(0.0, 3, 0.0, 1.0), (0.1, 3, 0.5, 0.8), (0.2, 3, 0.0, 0.8)])
    csv = tmp_path / "p.csv"
    prof.to_csv(csv)
    fmu = ssp_module.embed_profile(built["WallMoJoystick"], csv, tmp_path / "J.fmu")
    from fmpy.validation import validate_fmu
    assert validate_fmu(str(fmu)) == []
    res = simulate_fmu(str(fmu), stop_time=0.25, output_interval=0.01)
    want = np.array([prof.sample(t) for t in res["time"]])
    assert np.abs(res["alpha"] - want[:, 1]).max() < 1e-12 and (res["mode"] == 3).all()
    ssp = ssp_module.embed_profile_in_ssp(built["ssp"], csv, tmp_path / "run.ssp")
    values = ssp_module.scenario_values("lift")
    values["joystick.scenario"] = 0
    r = simulate_ssp(str(ssp), stop_time=0.05, step_size=1e-3, parameter_set=ssp_module.fmpy_parameter_set(values))
    assert abs(r["joystick.alpha"][-1] - prof.sample(0.05)[1]) < 1e-12


def test_embed_profile_refuses_a_bad_csv(built, tmp_path):
    csv = tmp_path / "bad.csv"
    csv.write_text("time,mode,alpha,knob\n0,3,0,1\n0.1,3,2,1\n")
    with pytest.raises(ValueError, match=r"bad\.csv:3"):
        ssp_module.embed_profile(built["WallMoJoystick"], csv, tmp_path / "J.fmu")


def test_fmpy_ssp_run_with_a_bad_parameter_says_why(built, capfd):
    """fmpy's SSP master instantiates without logging: the FMI front end still passes the error
    (fmi2Error) to fmpy's logger, and the slaves also write it to stderr."""
    values = ssp_module.scenario_values("install")
    values["plant.payload"] = 200.0
    with pytest.raises(Exception, match=r"fmi2ExitInitializationMode failed with status 3 \(error\)"):
        simulate_ssp(str(built["ssp"]), stop_time=0.01, step_size=1e-3,
                     parameter_set=ssp_module.fmpy_parameter_set(values))
    out, err = capfd.readouterr()
    assert "WallMoPlant 'plant': error: payload = 200.0 kg is outside the allowed range [40, 130] kg" in err
    assert "[ERROR] payload = 200.0 kg is outside the allowed range [40, 130] kg" in out


def test_wallmo_check_fails_on_a_broken_variant_with_the_message(built, tmp_path):
    _, entry, old, new, message = BROKEN[0]
    ssp = _broken(built["ssp"], tmp_path / "bad.ssp", entry, old, new)
    p = subprocess.run([sys.executable, "-m", "wallmo", "check", str(ssp)], capture_output=True, text=True,
                       timeout=600)
    assert p.returncode == 1
    assert f"{ssp}: {SSD} line " in p.stdout and message in p.stdout and "1 problem(s)" in p.stdout


def test_result_units_are_the_fmus_units(built):
    """The units sidecar of a result (wallmo.UNITS) says what the FMU variable behind each
    column declares; Booleans and Integers are counts or flags, "1"."""
    from wallmo import UNITS
    from wallmo.system.masters.run import SOURCES

    fmus = ssp_module.fmu_variables(built["ssp"])
    assert set(UNITS) == set(SOURCES) | {"time"} and UNITS["time"] == "s"
    for field, (comp, var) in SOURCES.items():
        v = fmus[comp][var]
        assert UNITS[field] == (v.unit if v.type == "Real" else "1"), field
