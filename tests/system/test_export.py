"""`wallmo export DIR`: the FMUs, the SSP and the FMI Cross-Check layout, checked with fmpy's own
cross-check functions (its layout validation, its epsilon-band comparison).

The default suite exports the default build's FMUs for linux64 only (the same layout code; a
portable build compiles the Windows front end with zig, minutes on a new machine); the long
tests run the whole `wallmo export DIR`.
"""
from __future__ import annotations

import getpass
import math
import socket
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.cross_check import validate_result
from fmpy.cross_check.validate_vendor_repo import validate_repo
from fmpy.util import read_csv, read_ref_opt_file

import wallmo
from tests.system.test_cli_errors import one_line_error, wallmo as wallmo_cli
from wallmo.operation import scenarios
from wallmo.system.export import folder as export_mod
from wallmo.system import fmu_build
from wallmo.system.export import reference

MODELS = tuple(fmu_build.SLAVES)
VERSION = wallmo.api.wallmo_version()


@pytest.fixture(scope="module")
def exported(built, tmp_path_factory) -> Path:
    """An export of the default build, linux64 only."""
    out = tmp_path_factory.mktemp("export") / "out"
    export_mod.export(out, VERSION, platforms=("linux64",), fmus=built)
    return out


def model_folders(out: Path, platforms=("linux64",)) -> list[tuple[str, Path]]:
    return [(m, out / export_mod.model_folder(p, VERSION, m)) for p in platforms for m in MODELS]


def simulate_as_the_cross_check(folder: Path, model: str) -> np.ndarray:
    """The FMU in ``folder`` run as fmpy's cross-check runs it (fmpy/cross_check/__main__.py:
    the _ref.opt's StepSize and StopTime, the _in.csv if there is one, the reference's columns)."""
    opt = read_ref_opt_file(str(folder / f"{model}_ref.opt"))
    ref = read_csv(str(folder / f"{model}_ref.csv"))
    inp = folder / f"{model}_in.csv"
    return simulate_fmu(str(folder / f"{model}.fmu"), validate=False, step_size=opt["StepSize"] or None,
                        stop_time=opt["StopTime"], input=read_csv(str(inp)) if inp.is_file() else None,
                        output=ref.dtype.names[1:])


def assert_within_the_epsilon_band(folder: Path, model: str) -> None:
    opt = read_ref_opt_file(str(folder / f"{model}_ref.opt"))
    ref = read_csv(str(folder / f"{model}_ref.csv"))
    result = simulate_as_the_cross_check(folder, model)
    assert validate_result(result, ref, opt["StartTime"], opt["StopTime"]) is None
    # the cross-check ran at the step the reference was made with and _ref.opt states
    assert np.array_equal(result["time"], ref["time"])


def machine_strings() -> list[str]:
    """What would betray the build machine in an exported text file."""
    found = [str(fmu_build.ROOT), sys.prefix, str(Path.home()), tempfile.gettempdir() + "/",
             f"/{getpass.getuser()}/", socket.gethostname()]
    return [s for s in found if len(s) > 2]


def test_layout_passes_fmpy_cross_check_validation(exported):
    fmus, results, problems = validate_repo(str(exported))
    assert (fmus, results, problems) == (len(MODELS), 0, [])
    top = sorted(p.name for p in exported.iterdir())
    assert top == sorted(["fmus", export_mod.MANIFEST, fmu_build.SSP_NAME, *(f"{m}.fmu" for m in MODELS)])
    for model, folder in model_folders(exported):
        has_inputs = any(v.causality == "input" for v in read_model_description(str(folder / f"{model}.fmu")).modelVariables)
        want = {f"{model}.fmu", f"{model}_ref.csv", f"{model}_ref.opt", "README.md"} | (
            {f"{model}_in.csv"} if has_inputs else set())
        assert {p.name for p in folder.iterdir()} == want


@pytest.mark.parametrize("model", MODELS)
def test_each_fmu_passes_the_epsilon_band_when_the_cross_check_runs_it(exported, model):
    assert_within_the_epsilon_band(exported / export_mod.model_folder("linux64", VERSION, model), model)


@pytest.mark.parametrize("model", MODELS)
def test_ref_opt_states_how_the_reference_was_made(exported, built, model):
    folder = exported / export_mod.model_folder("linux64", VERSION, model)
    opt = read_ref_opt_file(str(folder / f"{model}_ref.opt"))
    ref = read_csv(str(reference.reference_path(fmu_build.ROOT, model)))
    assert (folder / f"{model}_ref.csv").read_bytes() == reference.reference_path(fmu_build.ROOT, model).read_bytes()
    assert opt["StartTime"] == 0.0 and opt["StopTime"] == pytest.approx(reference.CASES[model].stop_time, abs=1e-12)
    assert opt["StepSize"] == opt["OutputIntervalLength"] == pytest.approx(float(ref["time"][1]), rel=1e-12)
    assert opt["RelTol"] == reference.REL_TOL
    experiment = read_model_description(str(built[model])).defaultExperiment
    assert float(experiment.stepSize) == scenarios.STEP
    # the DefaultExperiment's step where the case has at most 1000 of them; a longer case (the
    # joystick's 6 s) at the step fmpy doubles it to
    steps = opt["StopTime"] / scenarios.STEP
    doubled = scenarios.STEP * 2 ** max(0, math.ceil(math.log2(steps / 1000)))
    assert opt["StepSize"] == pytest.approx(doubled, rel=1e-12)


def test_ref_opt_refuses_a_reference_with_uneven_rows():
    ref = np.array([(0.0, 1.0), (0.001, 1.0), (0.003, 1.0)], dtype=[("time", float), ("y", float)])
    with pytest.raises(ValueError, match="not evenly spaced"):
        reference.ref_opt(ref, "x_ref.csv")


@pytest.mark.parametrize("model", MODELS)
def test_readme_describes_the_fmu_and_its_reproduction(exported, model, tmp_path):
    folder = exported / export_mod.model_folder("linux64", VERSION, model)
    text = (folder / "README.md").read_text()
    assert text.startswith(f"# {model}\n") and f"wallmo {VERSION}" in text and "linux64" in text
    for name in (f"{model}.fmu", f"{model}_ref.csv", f"{model}_ref.opt"):
        assert f"`{name}`" in text
    assert (f"`{model}_in.csv`" in text) == (folder / f"{model}_in.csv").is_file()
    # the README's fmpy command line gives the reference
    command = text.split("```\n")[1].strip()
    assert command.startswith("fmpy simulate ")
    fmpy_cli = Path(sys.executable).with_name("fmpy")
    p = subprocess.run([str(fmpy_cli), *command.split()[1:]], cwd=folder, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    # fmpy's command line writes booleans as True/False, which its read_csv does not read
    got = np.genfromtxt(folder / "out.csv", delimiter=",", names=True, dtype=None, deletechars="", encoding="utf-8")
    (folder / "out.csv").unlink()
    ref = read_csv(str(folder / f"{model}_ref.csv"))
    assert np.array_equal(got["time"], ref["time"])
    assert all(np.array_equal(got[n].astype(float), ref[n].astype(float)) for n in ref.dtype.names[1:])


def test_nothing_of_the_build_machine_in_the_files_export_writes(exported):
    texts = [p for p in exported.rglob("*") if p.suffix in (".md", ".opt", ".csv") or p.name == export_mod.MANIFEST]
    assert len(texts) == 1 + len(MODELS) * 3 + sum((exported / export_mod.model_folder("linux64", VERSION, m)
                                                    / f"{m}_in.csv").is_file() for m in MODELS)
    for path in texts:
        text = path.read_text()
        for s in machine_strings():
            assert s not in text, (path, s)


def test_manifest_lists_every_file_with_its_sha256(exported):
    import hashlib

    listed = {}
    for line in (exported / export_mod.MANIFEST).read_text().splitlines():
        digest, name = line.split("  ", 1)
        listed[name] = digest
    files = {str(p.relative_to(exported)) for p in exported.rglob("*") if p.is_file()} - {export_mod.MANIFEST}
    assert set(listed) == files
    assert all(hashlib.sha256((exported / n).read_bytes()).hexdigest() == d for n, d in listed.items())


def test_an_earlier_export_is_replaced_and_nothing_of_it_left(built, tmp_path):
    out = tmp_path / "out"
    export_mod.export(out, "0.0.9", platforms=("linux64",), fmus=built)
    export_mod.export(out, VERSION, platforms=("linux64",), fmus=built)
    assert not (out / "fmus" / "2.0" / "cs" / "linux64" / "wallmo" / "0.0.9").exists()
    assert validate_repo(str(out))[::2] == (len(MODELS), [])
    assert not [p for p in out.iterdir() if p.name.startswith(".")]      # no staging folder left


def test_a_folder_with_other_files_is_refused_and_left_alone(built, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    with pytest.raises(export_mod.ExportError, match="is not empty and holds no earlier export"):
        export_mod.export(out, VERSION, platforms=("linux64",), fmus=built)
    assert [p.name for p in out.iterdir()] == ["notes.txt"]
    export_mod.export(tmp_path / "second", VERSION, platforms=("linux64",), fmus=built)
    (tmp_path / "second" / "fmus" / "extra.csv").write_text("added later")
    with pytest.raises(export_mod.ExportError, match="an earlier export did not write .*extra.csv"):
        export_mod.export(tmp_path / "second", VERSION, platforms=("linux64",), fmus=built)


def test_api_export_is_exported_and_raises_run_error(tmp_path):
    assert "export" in wallmo.EXPORTS and "export" in wallmo.api.__all__
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(wallmo.RunError, match="is not empty"):
        wallmo.export(tmp_path)


def test_cli_export_help():
    p = wallmo_cli("export", "--help")
    assert p.returncode == 0 and "DIR" in p.stdout and "fmus/2.0/cs/<platform>/wallmo" in p.stdout
    assert "export" in wallmo_cli("--help").stdout


@pytest.mark.parametrize("args, status, text", [
    ((), 2, "the following arguments are required: DIR"),
    (("/proc/wallmo_export",), 1, "cannot write to the output folder /proc/wallmo_export"),
    (("{tmp}/a_file",), 1, "a_file: exists and is not a folder"),
    (("{tmp}/full",), 1, "full: is not empty and holds no earlier export (e.g. notes.txt)"),
])
def test_cli_export_errors_are_one_line(tmp_path, args, status, text):
    (tmp_path / "a_file").write_text("not a folder")
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "notes.txt").write_text("mine")
    p = wallmo_cli("export", *(a.format(tmp=tmp_path) for a in args))
    if status == 1:
        one_line_error(p, text)
    else:
        assert p.returncode == status and text in p.stderr and "Traceback" not in p.stderr
    assert (tmp_path / "full" / "notes.txt").read_text() == "mine"


def test_the_default_path_loads_nothing_export_needs(built):
    """An up-to-date check of the default build (what `wallmo run` does first) imports neither
    the export nor the documentation's renderer."""
    code = ("import sys; from wallmo.system import fmu_build; import wallmo.cli; "
            f"fmu_build.build_all({str(built['ssp'].parent)!r}, sync_sources=False); "
            "print(sorted(m for m in ('markdown', 'wallmo.system.export.folder', 'fmpy.cross_check') if m in sys.modules))")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == "[]"


# -- the whole export: portable FMUs for linux64 and win64 ------------------------------

@pytest.fixture(scope="module")
def full_export(tmp_path_factory) -> tuple[Path, subprocess.CompletedProcess]:
    out = tmp_path_factory.mktemp("full_export") / "out"
    return out, wallmo_cli("export", str(out), timeout=1800)


@pytest.mark.long
def test_wallmo_export_writes_a_clean_cross_check_layout_for_both_platforms(full_export):
    out, p = full_export
    assert p.returncode == 0, p.stderr
    assert f"wrote {out / export_mod.MANIFEST}" == p.stdout.splitlines()[-1]
    assert validate_repo(str(out)) == (2 * len(MODELS), 0, [])
    for model, folder in model_folders(out, export_mod.PLATFORMS):
        names = {n.split("/")[1] for n in zipfile.ZipFile(folder / f"{model}.fmu").namelist()
                 if n.startswith("binaries/") and n.count("/") > 1}
        assert names == {"linux64", "win64"}
        assert (folder / f"{model}.fmu").read_bytes() == (out / f"{model}.fmu").read_bytes()


@pytest.mark.long
@pytest.mark.parametrize("platform", export_mod.PLATFORMS)
@pytest.mark.parametrize("model", MODELS)
def test_every_exported_fmu_passes_the_epsilon_band(full_export, platform, model):
    out, p = full_export
    assert p.returncode == 0, p.stderr
    assert_within_the_epsilon_band(out / export_mod.model_folder(platform, VERSION, model), model)


@pytest.mark.long
def test_full_export_has_nothing_of_the_build_machine_and_can_be_redone(full_export):
    out, p = full_export
    assert p.returncode == 0, p.stderr
    for path in out.rglob("*"):
        if path.suffix in (".md", ".opt", ".csv") or path.name == export_mod.MANIFEST:
            text = path.read_text()
            assert not [s for s in machine_strings() if s in text], path
    again = wallmo_cli("export", str(out), timeout=1800)
    assert again.returncode == 0, again.stderr
    assert validate_repo(str(out))[::2] == (2 * len(MODELS), [])
