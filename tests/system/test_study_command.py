"""`wallmo study` needs nothing beyond wallmo's own dependencies (not toppra, which only the test
extra installs), loads no script by path, and a study that fails leaves its output folder as it was."""
from __future__ import annotations

import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from tests.optional import need

ROOT = Path(__file__).resolve().parents[2]


def test_scipy_is_a_runtime_dependency():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    runtime = {d.split(">")[0].split("=")[0].split("[")[0].strip() for d in project["dependencies"]}
    assert {"scipy", "tqdm"} <= runtime


def test_the_time_optimal_bound_is_part_of_the_package():
    """The study's bound comes from wallmo.system.studies.time_optimal; nothing of bench/ is imported."""
    code = ("import sys; from wallmo.system.studies import study; b = study.time_optimal_bounds([90.0], speeds=(3.0,)); "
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


def without_toppra(tmp_path: Path) -> dict[str, str]:
    """The environment of a subprocess that runs this wallmo where toppra is not installed: a
    package named toppra first on the path that fails to import, as a missing one does."""
    fake = tmp_path / "no_toppra"
    (fake / "toppra").mkdir(parents=True)
    (fake / "toppra" / "__init__.py").write_text(
        "raise ModuleNotFoundError(\"No module named 'toppra'\", name='toppra')\n")
    import wallmo
    return {"PYTHONPATH": f"{fake}{os.pathsep}{Path(wallmo.__file__).parents[1]}", "PATH": "/usr/bin",
            "WALLMO_FMU_BUILD": os.environ.get("WALLMO_FMU_BUILD", "")}


def test_the_safe_bound_section_needs_no_toppra(tmp_path, built):
    """The one part of the study that used toppra (the safe optimum's speed at 0.3 m and its
    braking, at 40 kg) on a real SSP run, where toppra cannot be imported; its numbers are
    toppra's where toppra is installed here."""
    code = ("import sys; from wallmo.system.studies import study; "
            f"rows = study.lift_bound_rows({str(built['ssp'])!r}, [], payloads=(40.0,)); "
            "print('\\n'.join(study._report_safe_bound(rows))); "
            "print('toppra' in sys.modules and sys.modules['toppra'] is not None)")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                       env=without_toppra(tmp_path), cwd="/")
    assert p.returncode == 0, p.stderr
    assert p.stdout.splitlines()[-1] == "False"
    assert "| 40 |" in p.stdout
    need("toppra")
    from wallmo.system.studies import time_optimal as to
    sd, a = to.safe_motion_at(40.0, 0.3, method="toppra")
    assert f"The safe optimal motion at 40 kg brakes at up to {a:.3g} m/s^2 and passes 0.3 m at {sd:.3g} m/s." \
        in p.stdout


@pytest.mark.long
def test_wallmo_study_runs_without_toppra_long(tmp_path, built):
    """The whole study as the README's install runs it (no toppra): it finishes, and writes
    results.md last (several minutes)."""
    out = tmp_path / "docs"
    p = subprocess.run([sys.executable, "-m", "wallmo", "study", "--ssp", str(built["ssp"]), "--out", str(out)],
                       capture_output=True, text=True, timeout=3600, env=without_toppra(tmp_path))
    assert p.returncode == 0, p.stderr
    assert p.stdout.splitlines()[-1] == f"wrote {out / 'results.md'}"
    text = (out / "results.md").read_text()
    assert "### Against the safe bound" in text and "The safe optimal motion at 40 kg" in text
    assert (out / "results" / "study.csv").is_file()


def test_a_study_that_fails_while_writing_leaves_docs_as_it_was(tmp_path, monkeypatch):
    """The runs are replaced by stand-ins (they take minutes); the study then fails while it
    writes, after its figures are written: docs/ keeps its old files byte for byte and gets no
    new one, and a folder that did not exist is not left behind."""
    from wallmo.system.studies import study

    monkeypatch.setattr(study, "run_study", lambda *a, **k: ([], {}, {}))
    for name in ("robustness_grid", "install_full_speed", "step_table", "lift_scenario", "lift_bound_rows",
                 "setpoint_modes"):
        monkeypatch.setattr(study, name, lambda *a, **k: [])
    monkeypatch.setattr(study, "operator_install", lambda *a, **k: ([], {}))
    monkeypatch.setattr(study, "PAYLOADS", ())

    def figures(results, folder):
        (folder / "lift_up_3_90kg.png").write_bytes(b"new figure")
        return [folder / "lift_up_3_90kg.png"]

    def fail(*a, **k):
        raise RuntimeError("the report failed")

    monkeypatch.setattr(study, "write_plots", figures)
    monkeypatch.setattr(study, "write_operator_plots", lambda *a, **k: [])
    monkeypatch.setattr(study, "report", fail)

    docs = tmp_path / "docs"
    (docs / "results").mkdir(parents=True)
    (docs / "results.md").write_text("the old results\n")
    (docs / "results" / "lift_up_3_90kg.png").write_bytes(b"old figure")
    (docs / "other.md").write_text("not the study's\n")
    before = {p.relative_to(docs): p.read_bytes() for p in docs.rglob("*") if p.is_file()}
    with pytest.raises(RuntimeError, match="the report failed"):
        study.run_all("unused.ssp", docs)
    after = {p.relative_to(docs): p.read_bytes() for p in docs.rglob("*") if p.is_file()}
    assert after == before
    assert sorted(p.name for p in docs.iterdir()) == ["other.md", "results", "results.md"]

    new = tmp_path / "new" / "docs"
    with pytest.raises(RuntimeError, match="the report failed"):
        study.run_all("unused.ssp", new)
    assert not (tmp_path / "new").exists()

