"""The FMUs' Windows front end (binaries/win64/<model>.dll) under wine, with the official
Windows embeddable CPython named by WALLMO_PYTHON_LIBRARY.

The native test host (tests/native/wallmo_host.c) is cross-compiled for Windows with zig and
runs the same plan as its Linux build; the results must agree within 1e-9 relative (wine's
C library computes some functions differently from glibc).  Skipped, with the reason, where
wine or zig is missing (Debian: ``apt-get install -y --no-install-recommends wine64``).  See
tests/native/wine.py for the download of the embeddable CPython and wine's needs.
"""
from __future__ import annotations

import csv
import shutil
from pathlib import Path

import pytest

from tests.native import host, wine as winelib
from wallmo.system.fmu_build import fmi_status

pytestmark = winelib.marks()
#: Relative agreement of the wine and the Linux run (wine's libm is not glibc's).
REL = 1e-9


@pytest.fixture(scope="module")
def python_dll(tmp_path_factory) -> Path:
    """The embeddable CPython's DLL in a copy of its folder without its python311._pth: that
    file alone would make CPython ignore PYTHONHOME and PYTHONPATH, and the front end's own
    settings (Py_IgnoreEnvironmentFlag, the home in the DLL's folder) are what is tested."""
    dll = winelib.embeddable_python()
    copy = tmp_path_factory.mktemp("embed") / dll.parent.name
    shutil.copytree(dll.parent, copy, ignore=shutil.ignore_patterns("*._pth"))
    return copy / dll.name


def read_result(path: Path) -> tuple[list[str], list[list[float]]]:
    with path.open(newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], [[float(x) for x in row] for row in rows[1:]]


def max_relative_difference(a: list[list[float]], b: list[list[float]]) -> float:
    """Largest |x - y| relative to the largest magnitude of x's column, over the values that
    differ (0 where all agree).  Relative to the column, not to the value itself: a joint
    speed that has decayed to 1e-11 rad/s at rest differs by 1e-19 under wine's libm, which
    is 1e-8 of itself and nothing of the signal."""
    scale = [max(abs(row[k]) for row in a) for k in range(len(a[0]))]
    worst = 0.0
    for ra, rb in zip(a, b, strict=True):
        for x, y, s in zip(ra, rb, scale, strict=True):
            if x != y:
                worst = max(worst, abs(x - y) / max(s, abs(y)))
    return worst


@pytest.mark.parametrize("model", ["WallMoJoystick", "WallMoPlant", "WallMoController"])
def test_windows_front_end_under_wine_matches_linux(built_windows, wine, python_dll, hosts, tmp_path, model):
    """The model alone on its reference case: the Windows host under wine, whose
    FMU starts the embeddable CPython, gives the Linux host's result within 1e-9 relative.
    The host's environment also names a PYTHONHOME and a PYTHONPATH whose json module raises:
    the CPython the front end starts must ignore both."""
    linux_host, windows_host = hosts
    poisoned = tmp_path / "poisoned"
    poisoned.mkdir()
    (poisoned / "json.py").write_text("raise ImportError('PYTHONPATH was read')\n")
    plan = host.alone_plan(model, built_windows[model], tmp_path / "fmu", tmp_path / "plan.txt", logging=True)
    linux = host.run(linux_host, plan, tmp_path / "linux.csv", cwd=tmp_path)
    assert linux.returncode == 0, linux.stderr
    wplan = winelib.windows_plan(plan, tmp_path / "plan_windows.txt")
    env = {fmi_status.PYTHON_ENV: winelib.windows_path(python_dll),
           "PYTHONHOME": winelib.windows_path(tmp_path / "no_such_home"),
           "PYTHONPATH": winelib.windows_path(poisoned)}
    run = wine.run(winelib.windows_path(windows_host), winelib.windows_path(wplan),
                   winelib.windows_path(tmp_path / "windows.csv"), cwd=tmp_path, env=env)
    assert run.returncode == 0, (run.returncode, run.stdout[-2000:], run.stderr[-4000:])
    assert "started CPython 3.11" in run.stderr and winelib.EMBED_DLL in run.stderr, run.stderr[-2000:]
    header_l, rows_l = read_result(tmp_path / "linux.csv")
    header_w, rows_w = read_result(tmp_path / "windows.csv")
    assert header_w == header_l and len(rows_w) == len(rows_l) > 1
    worst = max_relative_difference(rows_l, rows_w)
    print(f"{model}: {len(rows_l)} rows x {len(header_l)} columns, max relative difference {worst:.3g}")
    assert worst <= REL


def test_windows_front_end_refuses_a_bad_parameter_as_linux_does(built_windows, wine, python_dll, hosts, tmp_path):
    """h_int = 0 (below its minimum): both front ends return fmi2Error from
    fmi2ExitInitializationMode, where the slave checks it, with the slave's message, as the
    host reports (pythonfmu's own DLL returns fmi2OK there, and fmi2Discard from the first step)."""
    linux_host, windows_host = hosts
    plan = host.alone_plan("WallMoPlant", built_windows["WallMoPlant"], tmp_path / "fmu", tmp_path / "plan.txt", steps=2)
    m = host.Model(built_windows["WallMoPlant"], tmp_path / "fmu")
    plan.write_text(plan.read_text() + f"param a {m.ref('h_int')} 0.0\n")
    linux = host.run(linux_host, plan, tmp_path / "linux.csv", cwd=tmp_path)
    wplan = winelib.windows_plan(plan, tmp_path / "plan_windows.txt")
    run = wine.run(winelib.windows_path(windows_host), winelib.windows_path(wplan),
                   winelib.windows_path(tmp_path / "windows.csv"), cwd=tmp_path,
                   env={fmi_status.PYTHON_ENV: winelib.windows_path(python_dll)})
    refused = "WallMoPlant: fmi2ExitInitializationMode returned status 3"
    said = "[Error] WallMoPlant (logStatusError): h_int = 0.0 s is outside the allowed range"
    for p in (linux, run):
        assert p.returncode == 2 and refused in p.stderr and said in p.stderr, p.stderr[-3000:]
        assert "fmi2DoStep" not in p.stderr


def test_windows_front_end_says_what_python_it_needs(built_windows, wine, hosts, tmp_path):
    """No Python in the host and WALLMO_PYTHON_LIBRARY unset: fmi2Instantiate logs one fatal
    message saying what to set, and returns NULL (no crash)."""
    _, windows_host = hosts
    plan = host.alone_plan("WallMoJoystick", built_windows["WallMoJoystick"], tmp_path / "fmu", tmp_path / "plan.txt",
                           steps=2)
    wplan = winelib.windows_plan(plan, tmp_path / "plan_windows.txt")
    run = wine.run(winelib.windows_path(windows_host), winelib.windows_path(wplan),
                   winelib.windows_path(tmp_path / "windows.csv"), cwd=tmp_path)
    assert run.returncode == 2, run.stderr[-3000:]
    fatal = [line for line in run.stderr.splitlines() if line.startswith("[Fatal]")]
    assert len(fatal) == 1 and f"{fmi_status.PYTHON_ENV} is not set" in fatal[0], run.stderr[-3000:]
    assert "fmi2Instantiate returned NULL" in run.stderr
