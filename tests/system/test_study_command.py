"""`wallmo study` needs nothing beyond wallmo's own dependencies, and loads no script by path."""
from __future__ import annotations

import os
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_scipy_is_a_runtime_dependency():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    runtime = {d.split(">")[0].split("=")[0].split("[")[0].strip() for d in project["dependencies"]}
    assert {"scipy", "tqdm"} <= runtime


def test_the_time_optimal_bound_is_part_of_the_package():
    """The study's bound comes from wallmo.system.time_optimal; nothing of bench/ is imported."""
    code = ("import sys; from wallmo.system import study; b = study.time_optimal_bounds([90.0], speeds=(3.0,)); "
            "print(round(b[90.0]['free'], 6)); "
            "print(sorted(m for m in sys.modules if 'bench' in m))")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd="/")
    assert p.returncode == 0, p.stderr
    assert p.stdout.split("\n")[:2] == ["0.231962", "[]"]


def test_a_missing_dependency_is_one_line_and_leaves_no_folder(tmp_path, built):
    """A broken installation (scipy missing): one line naming it, exit 1, no empty results/."""
    fake = tmp_path / "fake"
    (fake / "scipy").mkdir(parents=True)
    (fake / "scipy" / "__init__.py").write_text("raise ModuleNotFoundError(\"No module named 'scipy'\", name='scipy')\n")
    out = tmp_path / "docs"
    import wallmo
    path = f"{fake}{os.pathsep}{Path(wallmo.__file__).parents[1]}"       # this wallmo, without scipy
    p = subprocess.run([sys.executable, "-m", "wallmo", "study", "--ssp", str(built["ssp"]), "--out", str(out)],
                       capture_output=True, text=True, timeout=300, env={"PYTHONPATH": path, "PATH": "/usr/bin"})
    assert p.returncode == 1 and "Traceback" not in p.stderr, p.stderr
    assert p.stderr.strip().splitlines() == [
        "wallmo: error: No module named 'scipy'; install wallmo with its dependencies (pip install -e .)"]
    assert not (out / "results").exists()
