"""The build (wallmo.system.fmu_build): valid, self-contained, deterministic and incremental FMUs."""
from __future__ import annotations

import hashlib
import re
import shutil
import subprocess
import sys
import uuid
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from wallmo.system import fmu_build
from wallmo.system.ssp import format as ssp_module

MODELS = tuple(fmu_build.SLAVES)
#: The builds the checkers judge: the default one, and the portable one that is given to other
#: tools (its bundled runtimes and the Windows front end compiled by zig: a long test).
BUILDS = (pytest.param("built", id="default"), pytest.param("built_portable", id="portable", marks=pytest.mark.long))


@pytest.mark.parametrize("build", BUILDS)
@pytest.mark.parametrize("model", MODELS)
def test_fmu_validates(request, build, model):
    fmu = request.getfixturevalue(build)[model]
    assert validate_fmu(str(fmu)) == []


def fmutool(*args: str) -> subprocess.CompletedProcess:
    """Run fmu-manipulation-toolbox's `fmutool` of this Python environment (a venv need not be on PATH)."""
    exe = Path(sys.executable).with_name("fmutool")
    return subprocess.run([str(exe) if exe.exists() else "fmutool", *args], capture_output=True, text=True,
                          timeout=600)


@pytest.mark.parametrize("build", BUILDS)
@pytest.mark.parametrize("model", MODELS)
def test_fmutool_check_finds_no_error(request, build, model):
    """fmu-manipulation-toolbox's checker (XSD conformity and FMI 2.0 semantics), as a user runs it."""
    p = fmutool("-input", str(request.getfixturevalue(build)[model]), "-check")
    log = p.stdout + p.stderr
    assert p.returncode == 0, log
    assert "This FMU seems to be compliant with FMI-2.0" in log and "No semantic error" in log, log
    assert not [line for line in log.splitlines() if line.startswith(("ERROR", "WARNING"))], log


def test_the_checkers_do_find_problems(built, tmp_path):
    """Both checkers fail on broken copies of the plant's modelDescription.xml, so their silence
    above means something: an undefined unit, an exact output listed as an initial unknown, and
    a start value on an output computed at initialisation (what pythonfmu alone would declare)."""
    from lxml import etree

    entries = ssp_module.read_zip(built["WallMoPlant"])
    md = entries["modelDescription.xml"]

    def broken(edit) -> str:
        root = etree.fromstring(md)
        edit(root)
        entries["modelDescription.xml"] = etree.tostring(root)
        bad = tmp_path / f"bad{len(list(tmp_path.iterdir()))}.fmu"
        ssp_module.write_zip(bad, entries)
        return str(bad)

    def var(root, name):
        return root.find(f"ModelVariables/ScalarVariable[@name='{name}']")

    def fmutool_errors(path):
        p = fmutool("-input", path, "-check")
        return [line for line in (p.stdout + p.stderr).splitlines() if line.startswith("ERROR")]

    bad = broken(lambda r: r.find("UnitDefinitions/Unit[@name='kg']").set("name", "kgg"))
    assert any('unit "kg"' in p and "is not defined" in p for p in validate_fmu(bad))
    qd1 = 1 + [v.get("name") for v in etree.fromstring(md).iter("ScalarVariable")].index("qd1")
    bad = broken(lambda r: r.find("ModelStructure/InitialUnknowns").insert(
        0, etree.Element("Unknown", index=str(qd1), dependencies="")))
    assert any("InitialUnknowns does not contain the expected set" in p for p in validate_fmu(bad))
    bad = broken(lambda r: var(r, "q1")[0].set("start", "1.0"))
    assert any('"q1"' in p and "calculated" in p for p in validate_fmu(bad))
    assert any("'q1': a start value is not allowed" in e for e in fmutool_errors(bad))


@pytest.mark.parametrize("model", MODELS)
def test_every_real_has_a_unit_with_si_exponents_and_a_declared_type(built, model):
    from lxml import etree

    root = etree.fromstring(zipfile.ZipFile(built[model]).read("modelDescription.xml"))
    units = {u.get("name"): u for u in root.iterfind("UnitDefinitions/Unit")}
    types = {t.get("name"): t[0] for t in root.iterfind("TypeDefinitions/SimpleType")}
    reals = root.findall("ModelVariables/ScalarVariable/Real")
    assert reals
    for real in reals:
        name, unit = real.getparent().get("name"), real.get("unit")
        assert unit in units, name
        want = fmu_build.UNITS[unit]
        base = units[unit].find("BaseUnit")
        if want.base is None:       # the path parameter s: m in Move/Lift, rad in Slide
            assert base is None and name in ("s", "s_dot")
        else:
            assert {k: int(e) for k, e in base.attrib.items()} == want.base, name
        if want.quantity:
            t = types[real.get("declaredType")]
            assert (t.get("quantity"), t.get("unit")) == (want.quantity, unit), name
        else:
            assert real.get("declaredType") is None
    assert {u for u in units} == {r.get("unit") for r in reals}      # no unused definitions
    for quantity, unit in (("Angle", "rad"), ("Length", "m"), ("Torque", "N.m")):
        if model == "WallMoPlant":
            assert types[quantity].get("unit") == unit
    mass = [r for r in reals if r.getparent().get("name") == "payload"]
    if model == "WallMoPlant":
        assert units["kg"].find("BaseUnit").attrib == {"kg": "1"} and float(mass[0].get("min")) > 0
        assert units["N.m"].find("BaseUnit").attrib == {"kg": "1", "m": "2", "s": "-2"}


@pytest.mark.parametrize("model", MODELS)
def test_model_structure_lists_every_output_and_the_initial_unknowns(built, model, core):
    md = read_model_description(str(built[model]))
    outputs = [v for v in md.modelVariables if v.causality == "output"]
    assert [u.variable for u in md.outputs] == outputs
    assert all(u.dependencies == [] for u in md.outputs)         # no direct feedthrough
    deps = fmu_build.initial_dependencies(model, core)
    assert {u.variable.name: tuple(d.name for d in u.dependencies) for u in md.initialUnknowns} == deps
    assert {v.name for v in outputs if v.initial == "calculated"} == set(deps)
    if model != "WallMoController":
        assert deps                                              # their start depends on parameters


@pytest.mark.parametrize("model", MODELS)
def test_units_ranges_and_descriptions_come_from_the_slave_table(built, model, core):
    table = {v.name: v for v in fmu_build.variables(model, core)}
    md = read_model_description(str(built[model]))
    assert {v.name for v in md.modelVariables} == set(table)
    for v in md.modelVariables:
        t = table[v.name]
        assert v.description == t.description and v.causality == t.causality and v.type == t.type
        assert v.unit == (t.unit if v.type == "Real" else None)
        if t.min is not None:
            assert float(v.min) == t.min
        if v.type in ("Integer", "Boolean"):
            assert v.variability == ("fixed" if v.causality == "parameter" else "discrete")
        if v.causality == "output":
            calculated = v.name in fmu_build.initial_dependencies(model, core)
            assert (v.initial, v.start is None) == (("calculated", True) if calculated else ("exact", False))


def test_guid_is_stable_and_no_generation_date(built):
    for model in MODELS:
        md = read_model_description(str(built[model]))
        inputs = fmu_build.fmu_inputs_hash(model)
        assert md.guid == str(uuid.uuid5(uuid.NAMESPACE_URL, f"urn:wallmo:{model}:{inputs}"))
        assert md.generationDateAndTime is None


def test_build_is_deterministic(built, tmp_path):
    again = fmu_build.build_all(tmp_path, force=True, sync_sources=False)
    for key, path in built.items():
        assert again[key].read_bytes() == path.read_bytes(), key
    with zipfile.ZipFile(built["ssp"]) as zf:
        assert {i.date_time for i in zf.infolist()} == {ssp_module.ZIP_DATE}


def test_build_is_idempotent(built):
    before = {k: (p.stat().st_mtime_ns, p.read_bytes()) for k, p in built.items()}
    again = fmu_build.build_all(built["ssp"].parent, sync_sources=False)
    assert {k: (p.stat().st_mtime_ns, p.read_bytes()) for k, p in again.items()} == before


def test_the_build_says_what_it_rebuilt(built, tmp_path):
    """Nothing when all is up to date; the SSP alone when only it is missing (the CLI's
    `wallmo build` prints this list, or "up to date")."""
    out = tmp_path / "out"
    shutil.copytree(built["ssp"].parent, out, ignore=shutil.ignore_patterns("*.lock"))
    rebuilt: list[str] = []
    fmu_build.build_all(out, sync_sources=False, rebuilt=rebuilt)
    assert rebuilt == []
    (out / "WallMo.ssp").unlink()
    fmu_build.build_all(out, sync_sources=False, rebuilt=rebuilt)
    assert rebuilt == ["WallMo.ssp"]


def test_build_fmus_py_builds_its_own_checkout(built, tmp_path):
    """A second checkout's build_fmus.py, run with the wallmo installed from this one, builds
    the second checkout's sources (here its core, changed) into its own build/."""
    second = tmp_path / "second"
    for name in ("src", "fmus", "ssp"):
        shutil.copytree(fmu_build.ROOT / name, second / name,
                        ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
    shutil.copy(fmu_build.ROOT / "build_fmus.py", second)
    with open(second / "src" / "wallmo" / "robot" / "params.py", "a") as f:
        f.write("\n# the second checkout's own change\n")
    p = subprocess.run([sys.executable, str(second / "build_fmus.py")], capture_output=True, text=True,
                       cwd=tmp_path, timeout=600)
    assert p.returncode == 0, p.stderr
    ours = second / "build" / "WallMoJoystick.fmu"
    assert str(ours) in p.stdout.splitlines()
    assert read_model_description(str(ours)).guid != read_model_description(str(built["WallMoJoystick"])).guid


def test_only_changed_inputs_rebuild(tmp_path):
    core = tmp_path / "core"
    shutil.copytree(fmu_build.CORE_SRC, core, ignore=shutil.ignore_patterns("__pycache__"))
    out = tmp_path / "out"
    first = fmu_build.build_fmu("WallMoJoystick", out, core_src=core)
    stamp = first.stat().st_mtime_ns
    assert fmu_build.build_fmu("WallMoJoystick", out, core_src=core).stat().st_mtime_ns == stamp
    guid = read_model_description(str(first)).guid
    with open(core / "robot" / "params.py", "a") as f:
        f.write("\n# changed\n")
    second = fmu_build.build_fmu("WallMoJoystick", out, core_src=core)
    assert read_model_description(str(second)).guid != guid


def core_copy(tmp_path: Path) -> Path:
    core = tmp_path / "core"
    shutil.copytree(fmu_build.CORE_SRC, core, ignore=shutil.ignore_patterns("__pycache__"))
    return core


def append(path: Path, code: str) -> int:
    """Append ``code`` to ``path``; return the line number its first line gets."""
    text = path.read_text()
    path.write_text(text + code)
    return text.count("\n") + 1


@pytest.mark.parametrize("code, module", [
    ("import numpy as np\n", "numpy"),                                       # at module level
    ("\n\ndef f():\n    import numpy\n    return numpy\n", "numpy"),        # lazily, in a function
    ("\n\nclass C:\n    def m(self):\n        from numpy.linalg import solve\n", "numpy.linalg"),
    ("\n\ndef f():\n    import importlib\n    return importlib.import_module('scipy')\n", "scipy"),
    ("\n\ndef f():\n    return __import__('fmpy')\n", "fmpy"),
    ("import json, matplotlib.pyplot\n", "matplotlib.pyplot"),
    ("import wallmo.robot.params\n", "wallmo.robot.params"),                            # the host's package
])
def test_core_importing_outside_the_standard_library_is_refused(tmp_path, code, module):
    core = core_copy(tmp_path)
    at = next(i for i, text in enumerate(code.split("\n")) if module.split(".")[0] in text)
    line = append(core / "robot" / "plant.py", code) + at
    with pytest.raises(ValueError) as e:
        fmu_build.core_files("WallMoPlant", core)
    msg = str(e.value)
    assert f"{core / 'robot' / 'plant.py'}:{line}: imports {module!r}, which is not in the standard library" in msg, msg
    assert msg.endswith("(robot/plant.py is bundled because wallmo_plant.py declares it in CORE_MODULES)"), msg
    assert msg.count("\n") == 2, msg                 # one problem: nothing else in the core is refused
    # and so no FMU is built from it; the joystick, which does not bundle the plant, is not refused
    with pytest.raises(ValueError, match=module):
        fmu_build.build_fmu("WallMoPlant", tmp_path / "out", core_src=core)
    assert not (tmp_path / "out" / "WallMoPlant.fmu").exists()
    assert "robot/plant.py" not in dict(fmu_build.core_files("WallMoJoystick", core))


@pytest.mark.parametrize("code, problem, reason", [
    # a host-side module imported is bundled, and refused for what it imports
    ("\n\ndef f():\n    from ..simulation import simulate\n",
     "imports 'numpy'", "(simulation.py is bundled because control/controller.py:{line} imports it)"),
    ("from .. import analysis\n", "imports 'numpy'", "(analysis.py is bundled because control/controller.py:{line} imports it)"),
    ("from ..system.masters import run\n", "imports 'numpy'",
     "(system/masters/run.py is bundled because control/controller.py:{line} imports it)"),
    ("from .nowhere import x\n", "{controller}:{line}: imports the core module 'control.nowhere', which is not bundled: "
     "{core} has no such module", ""),
    ("from ... import x\n", "{controller}:{line}: 'from ... import x' reaches outside the bundled modules", ""),
    ("\n\ndef f(name):\n    import importlib\n    return importlib.import_module(name)\n",
     "{controller}:{line}: imports a module by a computed name, which the build cannot check", ""),
], ids=["simulation", "analysis", "system", "missing", "outside", "computed"])
def test_core_importing_what_cannot_be_bundled_is_refused(tmp_path, code, problem, reason):
    core = core_copy(tmp_path)
    line = append(core / "control" / "controller.py", code) + max(i for i, text in enumerate(code.split("\n")) if "import" in text)
    with pytest.raises(ValueError) as e:
        fmu_build.core_files("WallMoController", core)
    msg = str(e.value)
    for text in (problem, reason):
        assert text.format(controller=core / "control" / "controller.py", core=core, line=line) in msg, msg


def test_host_side_modules_may_use_anything_and_a_missing_module_is_named(tmp_path):
    core = core_copy(tmp_path)
    before = fmu_build.core_files(None, core)
    (core / "extra.py").write_text("import fmpy\n")               # not reached, so not bundled: fine
    (core / "system" / "extra.py").write_text("from fmpy import simulate_fmu\n")
    assert "import numpy" in (core / "simulation.py").read_text()
    assert fmu_build.core_files(None, core) == before
    (core / "control" / "limits.py").unlink()
    with pytest.raises(ValueError, match=re.escape(f"imports the core module 'control.limits', which is not bundled: "
                                                   f"{core} has no such module")):
        fmu_build.core_files("WallMoController", core)


def test_the_standard_library_and_relative_imports_of_bundled_modules_pass():
    ok = b"from __future__ import annotations\nimport json, xml.etree.ElementTree\nfrom .params import DEFAULT\n" \
         b"def f():\n    import importlib\n    return importlib.import_module('csv')\n"
    assert fmu_build.import_problems(ok, "ok.py", bundled={"params"}) == []
    assert fmu_build.import_problems(b"from .params import DEFAULT\n", "slave.py") != []   # no bundle: refused


def test_relative_imports_in_a_bundled_subpackage_resolve_against_its_package(tmp_path):
    modules = {"robot", "robot.params", "control", "control.limits", "control.strategies", "control.strategies.base"}
    package = ("control", "strategies")
    ok = b"from .base import Strategy\nfrom ..limits import guard_path\nfrom ...robot import params\n"
    assert fmu_build.import_problems(ok, "s.py", bundled=modules, package=package) == []
    assert "'control.simulation', which is not bundled" in fmu_build.import_problems(
        b"from ..simulation import run\n", "s.py", bundled=modules, package=package)[0]
    assert "reaches outside" in fmu_build.import_problems(
        b"from ....x import y\n", "s.py", bundled=modules, package=package)[0]
    core = core_copy(tmp_path)                       # and through the build: a strategy importing numpy
    line = append(core / "control" / "strategies" / "paper.py", "\n\ndef f():\n    import numpy\n")
    with pytest.raises(ValueError, match=re.escape(f"{core / 'control' / 'strategies' / 'paper.py'}:{line + 3}: imports 'numpy'")):
        fmu_build.core_files("WallMoController", core)


def test_slave_importing_outside_the_standard_library_is_refused(tmp_path, monkeypatch):
    """The slave scripts and their shared helpers may import pythonfmu besides the standard library."""
    slave = tmp_path / "wallmo_joystick.py"
    text = fmu_build.SLAVES["WallMoJoystick"].read_text()
    slave.write_text(text + "\n\ndef f():\n    import numpy\n")
    monkeypatch.setitem(fmu_build.SLAVES, "WallMoJoystick", slave)
    with pytest.raises(ValueError, match=re.escape(f"{slave}:{text.count(chr(10)) + 4}: imports 'numpy'")):
        fmu_build.build_fmu("WallMoJoystick", tmp_path / "out")
    for path in (*fmu_build.SLAVES.values(), fmu_build.SUPPORT):
        if path != slave:
            assert fmu_build.import_problems(path.read_bytes(), str(path), allowed=fmu_build.SLAVE_IMPORTS,
                                              dynamic=True) == []


@pytest.mark.parametrize("model", MODELS)
def test_shared_helpers_are_bundled_beside_the_slave(built, model):
    private = fmu_build.support_module_name()
    with zipfile.ZipFile(built[model]) as zf:
        assert zf.read(f"resources/{private}.py") == fmu_build.SUPPORT.read_bytes()
        assert "resources/wallmo_fmu_support.py" not in zf.namelist()   # never the plain name
        staged = zf.read(f"resources/{fmu_build.SLAVES[model].name}").decode()
    # the bundled slave is the source with just its one import line pointing at the private name
    source = fmu_build.SLAVES[model].read_text()
    changed = [(a, b) for a, b in zip(source.splitlines(), staged.splitlines()) if a != b]
    assert len(source.splitlines()) == len(staged.splitlines()) and len(changed) == 1
    (a, b), = changed
    assert a.startswith("from wallmo_fmu_support import ") and b == a.replace("wallmo_fmu_support", private, 1)


def test_private_helpers_name_comes_from_the_content_only():
    data = fmu_build.SUPPORT.read_bytes()
    name = fmu_build.support_module_name()
    assert name == "_wallmo_fmu_support_" + hashlib.sha256(data).hexdigest()[:16]
    assert fmu_build.support_module_name(data) == name
    assert fmu_build.support_module_name(data + b"\n# changed\n") != name


def test_the_import_rewrite_is_strict():
    line = "from wallmo_fmu_support import Var, WallMoSlave  # bundled\n"
    text = '"""doc"""\nimport math\n' + line + "X = 1\n"
    assert fmu_build.stage_slave_source(text, "_p") == text.replace(line, "from _p import Var, WallMoSlave  # bundled\n")
    for bad in ("import math\n",                                        # no import line
                text + line,                                             # two
                text.replace(line, "  " + line),                         # not at the start of a line
                text.replace("from ", "from  "),                        # not the exact text
                text + "import wallmo_fmu_support\n"):                 # another import of it
        with pytest.raises(ValueError, match="wallmo_fmu_support"):
            fmu_build.stage_slave_source(bad, "_p", "slave.py")


def test_a_slave_without_the_import_line_fails_the_build(tmp_path, monkeypatch):
    slave = tmp_path / fmu_build.SLAVES["WallMoJoystick"].name
    slave.write_text(fmu_build.SLAVES["WallMoJoystick"].read_text().replace(
        "from wallmo_fmu_support import ", "from wallmo_fmu_support  import "))
    monkeypatch.setitem(fmu_build.SLAVES, "WallMoJoystick", slave)
    with pytest.raises(ValueError, match=re.escape(str(slave))):
        fmu_build.build_fmu("WallMoJoystick", tmp_path / "out", force=True)
    assert not (tmp_path / "out" / "WallMoJoystick.fmu").exists()


def test_source_tree_helpers_are_registered_without_touching_sys_path(tmp_path):
    import sys

    path_before = list(sys.path)
    support = fmu_build.load_support()
    assert sys.modules["wallmo_fmu_support"] is support and sys.path == path_before
    assert Path(support.__file__).resolve() == fmu_build.SUPPORT.resolve()
    assert fmu_build.load_support() is support                       # cached while unchanged
    other = tmp_path / fmu_build.SUPPORT.name
    other.write_bytes(fmu_build.SUPPORT.read_bytes() + b"\nMARK = 1\n")
    try:
        assert fmu_build.load_support(other).MARK == 1                # other content: loaded anew
    finally:
        assert fmu_build.load_support() is not support and not hasattr(fmu_build.load_support(), "MARK")


def test_shared_helpers_are_an_fmu_input(tmp_path, monkeypatch):
    before = {model: fmu_build.fmu_inputs_hash(model) for model in MODELS}
    changed = tmp_path / fmu_build.SUPPORT.name
    changed.write_bytes(fmu_build.SUPPORT.read_bytes() + b"\n# changed\n")
    monkeypatch.setattr(fmu_build.incremental, "SUPPORT", changed)
    assert all(fmu_build.fmu_inputs_hash(model) != before[model] for model in MODELS)
