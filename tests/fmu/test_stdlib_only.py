"""The FMUs' Python code runs on the standard library alone: no numpy, no site-packages.

Each built FMU is unzipped and driven by tests/fmu/stdlib_master.py in ``python -I -S``
(isolated, no site module: only the interpreter's standard library and the FMUs'
resources/ are importable), as pythonfmu's library would drive it, coupled as the SSD
connects them.  The results must equal fmpy's run of WallMo.ssp exactly.
"""
from __future__ import annotations

import json
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from wallmo.system import fmu_build
from wallmo.system.masters.resolved_scenario import resolve
from wallmo.system.masters.run import SOURCES, run_fmpy
from wallmo.system.ssp.format import COMPONENTS

MASTER = Path(__file__).with_name("stdlib_master.py")


def unzip_fmus(built, folder: Path) -> dict[str, str]:
    """{component: unzip folder} of the three built FMUs."""
    out = {}
    for comp, model in COMPONENTS.items():
        with zipfile.ZipFile(built[model]) as zf:
            zf.extractall(folder / model)
        out[comp] = str(folder / model)
    return out


def run_master(fmus: dict[str, str], scenario: str, strategy: str, steps: int, work: Path):
    """Run stdlib_master.py in ``python -I -S``; return (process, result or None)."""
    core = fmu_build.load_bundled_core()
    tables = {comp: fmu_build.variables(model, core) for comp, model in COMPONENTS.items()}
    job = {"fmus": fmus, "parameters": resolve(scenario, strategy, {}).values,
           "connections": fmu_build.connections(tables), "step": core.operation.scenarios.get(scenario).step,
           "steps": steps, "out": str(work / f"{scenario}_{strategy}.json")}
    job_file = work / f"{scenario}_{strategy}_job.json"
    job_file.write_text(json.dumps(job))
    proc = subprocess.run([sys.executable, "-I", "-S", str(MASTER), str(job_file)], cwd=work,
                          env={"PATH": "/usr/bin:/bin"}, capture_output=True, text=True, timeout=600)
    out = Path(job["out"])
    return proc, (json.loads(out.read_text()) if proc.returncode == 0 and out.is_file() else None)


def test_the_child_interpreter_has_no_numpy(tmp_path):
    """The harness's premise: numpy is installed here, but ``python -I -S`` cannot import it."""
    code = "import importlib.util, sys; print(importlib.util.find_spec('numpy') is None, 'site' in sys.modules)"
    proc = subprocess.run([sys.executable, "-I", "-S", "-c", code], cwd=tmp_path, env={"PATH": "/usr/bin:/bin"},
                          capture_output=True, text=True, timeout=600)
    assert proc.stdout.split() == ["True", "False"], proc.stderr
    assert np.__file__                      # and this process has it


@pytest.mark.parametrize("scenario, strategy", [("lift", "nominal"), ("lift", "paper"), ("lift", "robust"),
                                                ("slide", "paper"), ("move", "robust"), ("install", "nominal")])
def test_fmus_run_on_the_standard_library_alone_and_equal_fmpy(built, tmp_path, scenario, strategy):
    fmus = unzip_fmus(built, tmp_path)
    sc = fmu_build.load_bundled_core().operation.scenarios.get(scenario)
    steps = round(sc.stop_time / sc.step)           # the whole scenario
    proc, out = run_master(fmus, scenario, strategy, steps, tmp_path)
    assert proc.returncode == 0 and out is not None, proc.stderr
    # nothing outside the standard library but the FMUs' own files was loaded
    resources = [Path(f).resolve() / "resources" for f in fmus.values()]
    for name, file in out["modules"].items():
        assert file and any(Path(file).resolve().is_relative_to(r) for r in resources), (name, file)
    assert {n.split(".")[0] for n in out["modules"]} >= {"pythonfmu", "wallmo_plant", "wallmo_controller",
                                                         "wallmo_joystick"}
    assert not any(p.endswith("site-packages") for p in out["sys_path"]), out["sys_path"]
    # the same results, to the last bit, as fmpy's SSP master running the FMUs in this process
    ref = run_fmpy(built["ssp"], scenario, strategy).data
    assert len(ref) == len(out["rows"]) == steps
    for field, (comp, var) in SOURCES.items():
        got = np.array([row[f"{comp}.{var}"] for row in out["rows"]], dtype=ref[field].dtype)
        assert np.array_equal(got, ref[field]), field
    if scenario != "install":
        assert ref["sat1"].any() or ref["sat3"].any()   # the drives saturate: each strategy's own code ran
    assert np.ptp(ref["q1"]) > 0            # the arm moved


def test_a_bundled_numpy_import_fails_the_harness(built, tmp_path):
    """The harness can fail: the same FMUs with ``import numpy`` added to one bundled
    core module do not load in ``python -I -S``."""
    fmus = unzip_fmus(built, tmp_path)
    plant = Path(fmus["plant"]) / "resources" / fmu_build.CORE_DIR / "robot" / "plant.py"
    source = plant.read_text()
    assert "import numpy" not in source
    plant.write_text(source.replace("from __future__ import annotations\n",
                                    "from __future__ import annotations\nimport numpy\n", 1))
    proc, out = run_master(fmus, "lift", "nominal", 20, tmp_path)
    assert proc.returncode != 0 and out is None
    assert "No module named 'numpy'" in proc.stderr, proc.stderr
