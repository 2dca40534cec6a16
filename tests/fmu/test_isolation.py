"""The FMUs run on their bundled core only: never the project's ``wallmo``."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import fmpy
import numpy as np

from wallmo.system import fmu_build

#: Runs every FMU with fmpy in a process where ``wallmo`` cannot be imported.
CHILD = textwrap.dedent('''
    import importlib.abc, json, sys
    root, work, *fmus = sys.argv[1:]
    # drop the checkout from sys.path, but not a virtual environment that lives inside it
    sys.path[:] = [p for p in sys.path if p not in ("", ".")
                   and not (p.startswith(root) and not p.startswith(sys.prefix))]
    attempts = []

    class Block(importlib.abc.MetaPathFinder):
        """Make the project's package unimportable, and note who asked."""
        def find_spec(self, name, path=None, target=None):
            if name == "wallmo" or name.startswith("wallmo."):
                attempts.append(name)
                raise ModuleNotFoundError(f"blocked: {name}")
            return None

    sys.meta_path.insert(0, Block())
    import fmpy
    out = {"attempts": attempts, "results": {}, "dirs": {}, "slaves": {}}
    for fmu in fmus:
        model = fmu.rsplit("/", 1)[-1][:-4]
        unzip = fmpy.extract(fmu, f"{work}/{model}")
        res = fmpy.simulate_fmu(unzip, stop_time=0.02, output_interval=0.001)
        out["results"][model] = {n: [float(v) for v in res[n]] for n in res.dtype.names}
        out["dirs"][model] = str(unzip)
        with open(f"{unzip}/resources/slavemodule.txt") as f:
            slave = sys.modules[f.read().strip()]
        support = sys.modules[slave.Var.__module__]
        out["slaves"][model] = [slave.__file__, support.__name__, support.__file__, slave.Var is support.Var]
    out["attempts"] = attempts
    out["wallmo_loaded"] = sorted(n for n in sys.modules if n == "wallmo" or n.startswith("wallmo."))
    out["cores"] = {n: getattr(m, "__file__", None) for n, m in sys.modules.items()
                    if n.startswith("_wallmo_core_")}
    out["supports"] = {n: getattr(m, "__file__", None) for n, m in sys.modules.items()
                       if n.startswith("_wallmo_fmu_support_")}
    out["plain_support"] = sorted(n for n in sys.modules if n == "wallmo_fmu_support" or n.startswith("wallmo_fmu_support."))
    out["pythonfmu"] = sys.modules["pythonfmu"].__file__
    print(json.dumps(out), flush=True)
    import os
    os._exit(0)   # skip interpreter teardown: pythonfmu 0.7.0 may corrupt the heap there (tests/conftest.py)
''')


def test_fmus_run_where_the_project_is_not_importable(built, tmp_path):
    script = tmp_path / "child.py"
    script.write_text(CHILD)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "PYTHONSTARTUP")}
    fmus = [str(built[m]) for m in fmu_build.SLAVES]
    proc = subprocess.run([sys.executable, "-I", str(script), str(fmu_build.ROOT), str(tmp_path), *fmus],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["attempts"] == [] and out["wallmo_loaded"] == []
    tags = {"WallMoPlant": "plant", "WallMoController": "controller", "WallMoJoystick": "joystick"}
    for model, unzip in out["dirs"].items():
        mine = {n: f for n, f in out["cores"].items() if n.startswith(f"_wallmo_core_{tags[model]}_")}
        assert mine, out["cores"]
        for name, file in mine.items():
            assert file and Path(file).resolve().is_relative_to(Path(unzip).resolve() / "resources"), (name, file)
    # the slave is the FMU's own copy; its shared helpers are the module of the private,
    # content-hashed name, loaded from some FMU's resources/ (equal copies may be shared)
    all_resources = {Path(d).resolve() / "resources" for d in out["dirs"].values()}
    for model, (slave_file, support_name, support_file, same_var) in out["slaves"].items():
        resources = Path(out["dirs"][model]).resolve() / "resources"
        assert Path(slave_file).resolve().parent == resources, (model, slave_file)
        assert support_name == fmu_build.support_module_name((resources / f"{support_name}.py").read_bytes())
        assert Path(support_file).resolve().parent in all_resources, (model, support_file)
        assert Path(support_file).name == f"{support_name}.py"
        assert out["supports"][support_name] == support_file and same_var
    assert out["plain_support"] == []
    assert not any(Path(f).resolve().is_relative_to(fmu_build.ROOT) for f in out["supports"].values())
    assert str(tmp_path) in out["pythonfmu"]       # even pythonfmu is the FMU's bundled copy
    plant = out["results"]["WallMoPlant"]
    assert max(plant["q2"]) - min(plant["q2"]) < 1e-9


def test_fmu_ignores_the_hosts_wallmo(built, tmp_path):
    import wallmo.robot.plant   # the project's copy, loaded in this (host) process

    host_file = Path(wallmo.robot.plant.__file__).resolve()
    unzip = fmpy.extract(str(built["WallMoPlant"]), str(tmp_path / "plant"))
    res = fmpy.simulate_fmu(unzip, stop_time=0.01, output_interval=0.001)
    assert np.isfinite(res["q1"]).all()
    cores = [m for n, m in sys.modules.items() if n.startswith("_wallmo_core_plant_") and n.endswith(".plant")]
    assert cores and all(m.Plant is not wallmo.robot.plant.Plant for m in cores)
    assert all(Path(m.__file__).resolve() != host_file for m in cores)
    assert sys.modules["wallmo.robot.plant"] is wallmo.robot.plant
    # nor the project's plain copy of the shared helpers, loaded here by the build
    project_slave = fmu_build.load_slave("WallMoPlant")
    project_support = sys.modules[project_slave.Var.__module__]
    assert project_support is sys.modules["wallmo_fmu_support"] is fmu_build.load_support()
    assert Path(project_support.__file__).resolve() == fmu_build.SUPPORT.resolve()
    fmu_support = sys.modules[sys.modules["wallmo_plant"].Var.__module__]
    assert fmu_support is not project_support and fmu_support.__name__ == fmu_build.support_module_name()
    assert Path(fmu_support.__file__).resolve().parent.name == "resources"
    assert not Path(fmu_support.__file__).resolve().is_relative_to(fmu_build.ROOT)
    assert not any(Path(p).resolve() == fmu_build.SUPPORT.parent.resolve() for p in sys.path if p)


def test_fmu_instantiates_after_an_earlier_unzip_folder_is_gone(built, tmp_path):
    # pythonfmu imports a slave module once per process, then reruns its file in that module
    # to find the class: the stub must not read the (maybe deleted) folder it came from.
    first = fmpy.extract(str(built["WallMoJoystick"]), str(tmp_path / "first"))
    fmpy.simulate_fmu(first, stop_time=0.01, output_interval=0.001)
    shutil.rmtree(first)
    res = fmpy.simulate_fmu(str(built["WallMoJoystick"]), stop_time=0.01, output_interval=0.001)
    assert np.isfinite(res["alpha"]).all()
