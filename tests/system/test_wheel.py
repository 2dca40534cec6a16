"""A wheel built from the checkout carries what the build reads: installed into a fresh venv
outside the checkout, its ``wallmo run`` builds the FMUs from the wheel's copies of fmus/ and
ssp/ and runs, and ``wallmo check`` checks the SSP it built.

The wheel is built by pip in its isolated build environment (setuptools from the package
index), from a copy of what building it reads, so that nothing is written into the checkout.
The fresh venv gets the dependencies (numpy, fmpy, pythonfmu, ...) without a download: a
``.pth`` file adds the folders this test's own Python finds its packages in, after the venv's
site-packages, less any that holds a wallmo.  Python does not process the ``.pth`` files of a
folder that a ``.pth`` line adds, so an editable wallmo installed there stays out of the way:
the venv's wallmo is the wheel's (checked).
"""
from __future__ import annotations

import hashlib
import io
import json
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

CHECKOUT = Path(__file__).resolve().parents[2]
#: What building the wheel reads of the checkout: pyproject.toml and the files it names.
WHEEL_INPUTS = ("pyproject.toml", "README.md", "src", "fmus", "ssp")
#: The longest a step may take (pip, a first build of the FMUs), s.
TIMEOUT = 600


def call(args: list[str], **kwargs) -> subprocess.CompletedProcess:
    """``args`` run to its end, its output as text."""
    return subprocess.run(args, capture_output=True, text=True, timeout=TIMEOUT, **kwargs)


def build_wheel(base: Path) -> Path:
    """The wheel pip builds from a copy of WHEEL_INPUTS in ``base``."""
    project = base / "project"
    project.mkdir()
    for name in WHEEL_INPUTS:
        if (CHECKOUT / name).is_dir():
            shutil.copytree(CHECKOUT / name, project / name,
                            ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
        else:
            shutil.copy2(CHECKOUT / name, project / name)
    p = call([sys.executable, "-m", "pip", "wheel", "--no-deps", "-w", str(base / "dist"), str(project)])
    assert p.returncode == 0, p.stdout + p.stderr
    wheel, = (base / "dist").glob("wallmo-*.whl")
    return wheel


def fresh_venv(base: Path, wheel: Path) -> dict:
    """{"bin", "project", "cache", "work", "env"}: a fresh venv in ``base`` with ``wheel``
    installed, the copy it was built from, the per-user cache its wallmo builds into, a working
    folder outside the checkout, the environment to run it in."""
    folder = base / "venv"
    assert call([sys.executable, "-m", "venv", "--without-pip", str(folder)]).returncode == 0
    python = folder / "bin" / "python"
    # before the .pth below: pip would otherwise see (and offer to replace) the wallmo of this
    # test's environment
    p = call([sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps", "--no-index", str(wheel)])
    assert p.returncode == 0, p.stdout + p.stderr
    site = Path(call([str(python), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"]).stdout.strip())
    (site / "wallmo_test_dependencies.pth").write_text("".join(f"{d}\n" for d in dependency_folders()))
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV",
                                                          "WALLMO_FMU_BUILD")}
    env["XDG_CACHE_HOME"] = str(base / "cache")
    (base / "work").mkdir()
    return {"bin": folder / "bin", "project": base / "project", "cache": base / "cache", "work": base / "work",
            "env": env}


def dependency_folders() -> list[str]:
    """This test's environment's site-packages, where wallmo's dependencies are installed.  Not
    the rest of ``sys.path``: a test run earlier in the same process may have put an FMU's
    resources/ on it, whose pythonfmu copy has no binaries, and the build would take that one."""
    paths = sysconfig.get_paths()
    return [p for p in dict.fromkeys((paths["purelib"], paths["platlib"])) if Path(p).is_dir()]


def wallmo(venv: dict, *args: str) -> subprocess.CompletedProcess:
    """The venv's ``wallmo`` command with ``args``, run in a folder outside the checkout."""
    return call([str(venv["bin"] / "wallmo"), *args], cwd=venv["work"], env=venv["env"])


def checkout_paths(venv: dict) -> list[str]:
    """The paths that must not appear: the checkout's sources and build, and the copy the wheel
    was built from (not the whole checkout: this test's own venv, whose site-packages the fresh
    venv uses, may be in it, as CI's .venv is)."""
    return [str(CHECKOUT / name) for name in (*WHEEL_INPUTS, "build", "build_fmus.py")] + [str(venv["project"])]


def members(archive: bytes) -> dict[str, bytes]:
    """Name -> uncompressed content of each member of the zip ``archive``, and of the FMUs in it."""
    out = {}
    with zipfile.ZipFile(io.BytesIO(archive)) as z:
        for name in z.namelist():
            data = out[name] = z.read(name)
            if name.endswith(".fmu"):
                out.update({f"{name}/{k}": v for k, v in members(data).items()})
    return out


def built_paths(build: subprocess.CompletedProcess) -> dict[str, Path]:
    """File name -> path of each file ``wallmo build`` printed (it also prints what each FMU
    bundles, and its last line says what it rebuilt)."""
    return {Path(p).name: Path(p) for p in build.stdout.splitlines()[:-1] if Path(p).is_absolute()}


def test_a_wheel_installed_outside_the_checkout_builds_runs_and_checks(tmp_path):
    """One test (the venv is its longest part; xdist would make it once per worker for two)."""
    venv = fresh_venv(tmp_path, build_wheel(tmp_path))
    run = wallmo(venv, "run", "lift", "--stop-time", "0.5")
    assert run.returncode == 0, run.stderr
    installed_wallmo_reads_the_package_data(venv)
    build = wallmo(venv, "build")
    ssp = the_run_built_the_fmus_from_the_wheel(venv, run, build)
    p = wallmo(venv, "check", str(ssp))
    assert p.returncode == 0, p.stdout + p.stderr
    assert p.stdout.strip() == f"{ssp}: 0 problem(s)"


def installed_wallmo_reads_the_package_data(venv: dict) -> None:
    """The venv's wallmo is the wheel's, reads its FMU sources from the wheel's package data,
    builds into the per-user cache and imports nothing of the checkout."""
    code = ("import json, sys; import wallmo; from wallmo.system import fmu_build as b; "
            "print(json.dumps({'wallmo': wallmo.__file__, 'checkout': b.CHECKOUT and str(b.CHECKOUT), "
            "'sources': [str(p) for p in (*b.SLAVES.values(), b.SUPPORT, b.FMI_STATUS_SRC)], "
            "'build_root': str(b.BUILD_ROOT), 'loaded': [getattr(m, '__file__', None) or '' "
            "for m in list(sys.modules.values())]}))")
    p = call([str(venv["bin"] / "python"), "-c", code], cwd=venv["work"], env=venv["env"])
    assert p.returncode == 0, p.stderr
    found = json.loads(p.stdout)
    package = venv["bin"].parent.resolve()
    assert Path(found["wallmo"]).resolve().is_relative_to(package)
    assert found["checkout"] is None
    for source in found["sources"]:
        assert Path(source).is_file() and Path(source).resolve().is_relative_to(package), source
        assert "/wallmo/_sources/fmus/" in source
    assert Path(found["build_root"]).is_relative_to(venv["cache"] / "wallmo")
    assert not [f for f in found["loaded"] for c in checkout_paths(venv) if f.startswith(c)]


def the_run_built_the_fmus_from_the_wheel(venv: dict, run: subprocess.CompletedProcess,
                                          build: subprocess.CompletedProcess) -> Path:
    """``wallmo run`` succeeded on the SSP it built in the per-user cache, which ``wallmo build``
    then finds up to date, and no path of the checkout is in what they wrote; the SSP's path."""
    assert "wrote out/summary.json" in run.stdout
    assert build.returncode == 0, build.stderr
    built = built_paths(build)
    up_to_date = build.stdout.splitlines()[-1]
    folder = built["WallMo.ssp"].parent
    assert up_to_date == f"up to date: nothing to rebuild in {folder}"      # the run built it there
    assert folder.is_relative_to(venv["cache"] / "wallmo")
    assert sorted(built) == ["WallMo.ssp", "WallMoController.fmu", "WallMoJoystick.fmu", "WallMoPlant.fmu"]
    summary = json.loads((venv["work"] / "out" / "summary.json").read_text())
    assert summary["provenance"]["ssp"]["sha256"] == hashlib.sha256(built["WallMo.ssp"].read_bytes()).hexdigest()
    assert summary["provenance"]["scenario"] == "lift" and summary["nominal"]["duration_s"] == 0.5
    for text in (run.stdout, run.stderr, build.stdout, build.stderr, json.dumps(summary)):
        assert not [c for c in checkout_paths(venv) if c in text], text
    for path in built.values():
        for name, data in members(path.read_bytes()).items():
            assert not [c for c in checkout_paths(venv) if c.encode() in data], f"{path}: {name}"
    return built["WallMo.ssp"]
