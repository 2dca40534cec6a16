"""Each FMU bundles the core modules its slave reaches and nothing else; the build says which,
and a module an FMU does not bundle is no input of it."""
from __future__ import annotations

import json
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description

from wallmo.system import fmu_build
from wallmo.system.fmu_build import reach
from wallmo.system.ssp.format import COMPONENTS, scenario_values

from .test_build import append, core_copy

MODELS = tuple(fmu_build.SLAVES)
CORE = f"resources/{fmu_build.CORE_DIR}/"
#: The sides of the core: the arm with its drives, its control, the operator's side.
ROBOT = {"robot"} | {f"robot.{m}" for m in ("params", "state", "kinematics", "dynamics", "drives", "plant")}
CONTROL = {"control"} | {f"control.{m}" for m in ("primitives", "pathspeed", "limits", "payload", "prediction",
                                                   "controller", "strategies", "strategies.base",
                                                   "strategies.nominal", "strategies.paper", "strategies.robust")}
OPERATION = {"operation"} | {f"operation.{m}" for m in ("joystick", "operator", "scenarios")}


def bundled(fmu: Path) -> dict[str, bytes]:
    """The files of ``fmu``'s resources/_wallmo_core (relative path -> bytes)."""
    with zipfile.ZipFile(fmu) as zf:
        return {n[len(CORE):]: zf.read(n) for n in zf.namelist() if n.startswith(CORE)}


def modules(fmu: Path) -> set[str]:
    """The dotted names of the core modules ``fmu`` bundles."""
    return {fmu_build.module_name(rel) for rel in bundled(fmu) if rel.endswith(".py")} - {""}


@pytest.mark.parametrize("model", MODELS)
def test_each_fmu_holds_exactly_its_computed_bundle(built, model):
    files = bundled(built[model])
    expected = dict(fmu_build.core_files(model))
    assert set(files) == set(expected) | {"BUNDLE_ID", fmu_build.MANIFEST}
    for rel, data in expected.items():
        assert files[rel] == data == (fmu_build.BUNDLE_INIT if rel == "__init__.py"
                                      else (fmu_build.CORE_SRC / rel).read_bytes())
    assert files[fmu_build.MANIFEST].decode().splitlines() == sorted(expected)
    assert files["BUNDLE_ID"].decode().strip() == fmu_build.core_bundle_id(model)
    # no other module of the core, host-side or not, is in the FMU
    core_modules = {fmu_build.module_name(p.relative_to(fmu_build.CORE_SRC).as_posix())
                    for p in fmu_build.CORE_SRC.rglob("*.py") if "__pycache__" not in p.parts}
    assert modules(built[model]) == set(fmu_build.bundled_modules(model)) < core_modules
    assert not {"simulation", "analysis", "robot.arrays", "cli", "system"} & modules(built[model])


def test_the_plant_bundles_the_arm_alone_and_no_fmu_another_sides_modules(built):
    plant, controller, joystick = (modules(built[m]) for m in ("WallMoPlant", "WallMoController", "WallMoJoystick"))
    assert plant == ROBOT
    assert controller == (ROBOT - {"robot.plant"}) | CONTROL | {"signals"}
    assert not controller & (OPERATION | {"robot.plant"})
    assert joystick >= OPERATION and not joystick & ({"robot.plant", "robot.dynamics", "robot.state"}
                                                     | CONTROL - {"control", "control.primitives"})


def test_reached_core_follows_relative_imports_and_says_why():
    why = reach.reached_core({"robot.plant": "declared"})
    assert set(why) == ROBOT
    assert why["robot.plant"] == "declared" and re.fullmatch(r"robot/plant\.py:\d+ imports it", why["robot.dynamics"])
    strategies = reach.reached_core({"control.strategies": "declared"})
    assert {"control.strategies.robust", "control.pathspeed", "control.limits"} <= set(strategies)
    assert "control.controller" not in strategies


def slave_copy(tmp_path: Path, monkeypatch, model: str, edit) -> Path:
    """A copy of ``model``'s slave, its text changed by ``edit``, that the build takes instead."""
    slave = tmp_path / fmu_build.SLAVES[model].name
    slave.write_text(edit(fmu_build.SLAVES[model].read_text()))
    monkeypatch.setitem(fmu_build.SLAVES, model, slave)
    return slave


def test_a_slave_using_an_undeclared_core_module_is_refused(tmp_path, monkeypatch):
    """The plant slave reaching the joint-limit guard without declaring it: the build refuses
    it, naming the file, the line and the module, and writes no FMU."""
    use = "\n\ndef margin(core):\n    return core.control.limits.MARGIN\n"
    line = fmu_build.SLAVES["WallMoPlant"].read_text().count("\n") + 4
    slave = slave_copy(tmp_path, monkeypatch, "WallMoPlant", lambda text: text + use)
    with pytest.raises(ValueError, match=re.escape(f"{slave}:{line}: uses core.control.limits, which its CORE_MODULES "
                                                   "does not declare")):
        fmu_build.build_fmu("WallMoPlant", tmp_path / "out")
    assert not (tmp_path / "out" / "WallMoPlant.fmu").exists()
    # declared, it is bundled with what it imports
    slave.write_text(slave.read_text().replace('CORE_MODULES = (', 'CORE_MODULES = ("control.limits", '))
    assert set(fmu_build.bundled_modules("WallMoPlant")) == ROBOT | {"control", "control.limits"}


@pytest.mark.parametrize("source, problem", [
    (b'CORE_MODULES = ("robot.params",)\n', "CORE_MODULES declares 'robot.params', which it never uses as core.robot.params"),
    (b'CORE_MODULES = ("params",)\nx = core.robot.params\n', "CORE_MODULES declares 'params', which is not a module"),
    (b'CORE_MODULES = ("nowhere",)\nx = core.nowhere\n', "CORE_MODULES declares 'nowhere', which is not a module"),
    (b'CORE_MODULES = ("strategies.base",)\nx = core.control.strategies\n', "declares 'strategies.base', which is not a module"),
    (b'CORE_MODULES = ("robot.params",)\nx = core.robot.params\ny = getattr(core, "plant")\n',
     "s.py:3: reaches the core by a computed name"),
    (b'CORE_MODULES = tuple(["params"])\nx = core.robot.params\n', "CORE_MODULES must be assigned once, a literal tuple"),
    (b'def f(self):\n    return self._core.robot.plant\n', "s.py:2: uses core.robot.plant, which its CORE_MODULES does not declare"),
])
def test_the_declared_core_is_what_the_file_uses(source, problem):
    roots, problems = reach.root_problems(source, "s.py")
    assert any(problem in p for p in problems), problems


def test_the_slaves_and_helpers_declare_what_they_use():
    for where, data in fmu_build.bundle.fmu_code():
        roots, problems = reach.root_problems(data, where)
        assert problems == [] and roots, where


def test_a_module_an_fmu_does_not_bundle_is_no_input_of_it(tmp_path):
    """Changing a controller-only module changes the controller's inputs, not the plant's nor
    the joystick's; the scenarios are the plant's inputs only through its defaults."""
    core = core_copy(tmp_path)

    def keys() -> dict[str, str]:
        return {model: fmu_build.fmu_inputs_hash(model, core) for model in MODELS}

    def changed(rel: str, edit) -> set[str]:
        before = keys()
        (core / rel).write_text(edit((core / rel).read_text()))
        after = keys()
        return {model for model in MODELS if after[model] != before[model]}

    comment = lambda text: text + "\n# changed\n"      # noqa: E731
    assert changed("control/controller.py", comment) == {"WallMoController"}
    assert changed("control/strategies/robust.py", comment) == {"WallMoController"}
    assert changed("robot/plant.py", comment) == {"WallMoPlant"}
    assert changed("operation/operator.py", comment) == {"WallMoJoystick"}
    assert changed("robot/params.py", comment) == set(MODELS)
    # the scenarios' text is not the plant's input, its defaults are
    assert changed("operation/scenarios.py", comment) == {"WallMoJoystick"}
    assert changed("operation/scenarios.py", lambda text: text.replace('DEFAULT_SCENARIO = "install"',
                                                             'DEFAULT_SCENARIO = "lift"')) == set(MODELS)


def test_a_controller_change_does_not_rebuild_the_plant(tmp_path):
    core = core_copy(tmp_path)
    out = tmp_path / "out"
    plant = fmu_build.build_fmu("WallMoPlant", out, core_src=core)
    stamp = plant.stat().st_mtime_ns
    append(core / "control" / "controller.py", "\n# changed\n")
    rebuilt: list[str] = []
    assert fmu_build.build_fmu("WallMoPlant", out, core_src=core, rebuilt=rebuilt) == plant
    assert rebuilt == [] and plant.stat().st_mtime_ns == stamp
    append(core / "robot" / "dynamics.py", "\n# changed\n")         # a module the plant bundles: rebuilt
    fmu_build.build_fmu("WallMoPlant", out, core_src=core, rebuilt=rebuilt)
    assert rebuilt == ["WallMoPlant.fmu"]


@pytest.mark.parametrize("model", MODELS)
def test_the_defaults_are_the_default_scenarios_to_the_bit(built, model, core):
    """The plant and the controller bundle no scenarios: the build writes the default scenario's
    start values and DefaultExperiment into the FMU, and they reach modelDescription.xml exactly."""
    with zipfile.ZipFile(built[model]) as zf:
        data = zf.read(f"resources/{fmu_build.DEFAULTS_FILE}")
    assert data == fmu_build.defaults_json(model, core)
    defaults = json.loads(data)
    name = core.operation.scenarios.DEFAULT_SCENARIO
    comp = next(c for c, m in COMPONENTS.items() if m == model)
    values = {k.split(".", 1)[1]: v for k, v in scenario_values(name, core).items() if k.startswith(comp + ".")}
    assert defaults["scenario"] == name and values
    assert defaults["start"] == values and all(type(defaults["start"][k]) is type(v) for k, v in values.items())
    md = read_model_description(str(built[model]))
    starts = {v.name: v.start for v in md.modelVariables}
    for key, value in values.items():
        assert type(value)(starts[key]) == value, key
    sc = core.operation.scenarios.get(name)
    assert (float(md.defaultExperiment.stopTime), float(md.defaultExperiment.stepSize)) == \
        (defaults["experiment"]["stop_time"], defaults["experiment"]["step_size"]) == \
        (round(sc.n_steps * sc.step, 12), sc.step)


def test_the_build_says_what_each_fmu_bundles(built):
    lines = fmu_build.bundle_summary()
    assert lines == [f"{model}.fmu bundles the core modules {', '.join(sorted(modules(built[model])))}"
                     for model in MODELS]
    assert lines[0] == ("WallMoPlant.fmu bundles the core modules robot, robot.drives, robot.dynamics, "
                        "robot.kinematics, robot.params, robot.plant, robot.state")
    p = subprocess.run([sys.executable, str(fmu_build.ROOT / "build_fmus.py"), "--out", str(built["ssp"].parent)],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0 and p.stdout.splitlines()[-3:] == lines, p.stdout + p.stderr
