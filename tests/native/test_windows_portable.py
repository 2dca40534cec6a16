"""The portable win64 FMUs under wine, with no Windows Python anywhere: each carries its own CPython.

The native hosts (tests/native/wallmo_host.c, fmi_states_host.c) are cross-compiled for Windows
with zig and run the portable FMUs (``build_all(..., portable=True)``) under wine with nothing
but wine's own variables: no WALLMO_PYTHON_LIBRARY, no Python in the wine prefix, and wine's
built-in C++ runtime switched off (wine.py's WINDOWS_AS_SHIPPED), so the front end must start
the CPython runtime in binaries/win64/python and load Microsoft's C++ runtime from there, as on
a bare Windows 10.  Results must agree with Linux within 1e-9 relative (wine's C library computes
some functions differently from glibc).  Long tests: zig's first Windows compile takes minutes.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from fmpy.util import read_csv

from tests.native import host, wine as winelib
from tests.native.test_fmi_states_native import SOURCE as STATES_SOURCE
from tests.native.test_fmi_states_native import misuse_plan, misuse_problems, parse, plan as states_plan, \
    table_problems
from tests.native.test_native_host import matches_reference
from wallmo.system.fmu_build import fmi_status
from wallmo.system import fmu_build
from wallmo.system.fmu_build.runtime_windows import RUNTIME_DIR
from wallmo.system.masters.run import run_fmpy

pytestmark = winelib.marks()
MODELS = tuple(fmu_build.SLAVES)
#: Relative agreement of a wine run and a Linux one (wine's libm is not glibc's).
REL = 1e-9


@pytest.fixture(scope="module")
def bare_wine(wine):
    """The module's wine, checked to hold no Windows Python: no python3*.dll in its prefix."""
    found = sorted(Path(wine.env["WINEPREFIX"]).glob("drive_c/**/python3*.dll"))
    assert not found, f"the wine prefix has a Windows Python: {found}"
    return wine


@pytest.fixture(scope="module")
def states_host(tmp_path_factory) -> Path:
    """tests/native/fmi_states_host.c built for Windows."""
    return fmi_status.compile_c(STATES_SOURCE, tmp_path_factory.mktemp("states") / "fmi_states_host.exe",
                                flags=("-std=c99", "-O2", "-s", "-Wall", "-Wextra", "-Werror"), libs=(),
                                headers=host.headers(), cc=fmi_status.windows_compiler())


def run_windows(wine, program: Path, plan: Path, *outputs: Path, cwd: Path, env: dict[str, str] | None = None):
    """``program`` (a Windows host) on ``plan`` (Linux paths, made Windows paths) under wine,
    as shipped (wine.py's WINDOWS_AS_SHIPPED) plus ``env``."""
    wplan = winelib.windows_plan(plan, plan.with_suffix(".windows.txt"))
    return wine.run(winelib.windows_path(program), winelib.windows_path(wplan), *map(winelib.windows_path, outputs),
                    cwd=cwd, env={**winelib.WINDOWS_AS_SHIPPED, **(env or {})})


def started_bundled(stderr: str, folder: Path) -> bool:
    """Whether the front end says it started the CPython bundled in the FMU unzipped in ``folder``."""
    dll = winelib.windows_path(folder / RUNTIME_DIR / winelib.EMBED_DLL)
    return f"started CPython 3.11.9 ({dll})" in stderr


@pytest.mark.parametrize("model", MODELS)
def test_each_portable_fmu_alone_reproduces_its_reference_under_wine(built_portable, bare_wine, hosts, tmp_path,
                                                                     model):
    """The Windows host runs the FMU alone on its reference case and gets <Model>_ref.csv within
    1e-9 relative, with the CPython bundled in the FMU.  The host's environment names a
    PYTHONHOME and a PYTHONPATH whose json module raises: the bundled CPython ignores both."""
    _, windows_host = hosts
    poisoned = tmp_path / "poisoned"
    poisoned.mkdir()
    (poisoned / "json.py").write_text("raise ImportError('PYTHONPATH was read')\n")
    folder = tmp_path / "fmu"
    plan = host.alone_plan(model, built_portable[model], folder, tmp_path / "plan.txt", logging=True)
    run = run_windows(bare_wine, windows_host, plan, tmp_path / "windows.csv", cwd=tmp_path,
                      env={"PYTHONHOME": winelib.windows_path(tmp_path / "no_such_home"),
                           "PYTHONPATH": winelib.windows_path(poisoned)})
    assert run.returncode == 0, (run.returncode, run.stderr[-4000:])
    assert started_bundled(run.stderr, folder), run.stderr[-2000:]
    matches_reference(model, tmp_path / "windows.csv")


@pytest.mark.parametrize("scenario, strategy", [("install", "nominal"), ("lift", "robust")])
def test_portable_ssp_coupled_under_wine_agrees_with_linux_fmpy(built_portable, bare_wine, hosts, tmp_path,
                                                                scenario, strategy):
    """The SSP's three portable FMUs coupled as its SSD says, in the Windows host under wine
    (one bundled CPython started, the other two FMUs running in it), against fmpy's run of the
    same SSP on Linux: every result field within 1e-9 of its largest magnitude."""
    _, windows_host = hosts
    plan = host.ssp_plan(built_portable["ssp"], scenario, strategy, tmp_path, tmp_path / "plan.txt", logging=True)
    run = run_windows(bare_wine, windows_host, plan, tmp_path / "windows.csv", cwd=tmp_path)
    assert run.returncode == 0, (run.returncode, run.stderr[-4000:])
    assert run.stderr.count("started CPython 3.11.9") == 1, run.stderr[-3000:]
    assert run.stderr.count("running in the CPython 3.11.9") == 2, run.stderr[-3000:]
    fm = run_fmpy(built_portable["ssp"], scenario, strategy)
    got = read_csv(str(tmp_path / "windows.csv"))
    assert len(got) == len(fm.data) and np.max(np.abs(got["time"] - fm.data["time"])) <= 1e-12
    worst, field = max((scaled_difference(fm.data[n], got[n]), n) for n in fm.data.dtype.names if n != "time")
    print(f"{scenario}/{strategy}: {len(got)} rows, largest difference {worst:.3g} of {field}'s largest magnitude")
    assert worst <= REL, field


def scaled_difference(want: np.ndarray, got: np.ndarray) -> float:
    """The largest |got - want| over the largest |want| of the column (0: none; relative to
    the column's scale, as a coupled run's torques cross zero, where wine's last-bit differences
    in a transcendental function, fed back by the controller, are large relative to the value)."""
    diff = float(np.max(np.abs(got.astype(float) - want.astype(float))))
    scale = float(np.max(np.abs(want.astype(float))))
    return diff / scale if scale else diff


@pytest.mark.parametrize("model", MODELS)
def test_portable_fmu_state_table_under_wine_as_on_linux(built_portable, bare_wine, states_host, tmp_path, model):
    """Every co-simulation function in every state, from the Windows C host: the statuses, the
    refusals and the states afterwards of tests/fmu/fmi_states.py's table, which the Linux
    runs check too; then the FMU-state functions given pointers the instance did not hand out
    are refused with fmi2Error and both instances go on working."""
    p = states_plan(built_portable[model], tmp_path / "fmu", tmp_path / "plan.txt")
    proc = run_windows(bare_wine, states_host, p, cwd=tmp_path)
    assert proc.returncode == 0, (proc.returncode, proc.stderr[-3000:], proc.stdout[-3000:])
    problems = table_problems(parse(proc.stdout))
    assert not problems, "\n".join(problems)
    proc = run_windows(bare_wine, states_host, misuse_plan(p), cwd=tmp_path)
    assert proc.returncode == 0, (proc.returncode, proc.stderr[-3000:], proc.stdout[-3000:])
    problems = misuse_problems(proc.stdout)
    assert not problems, "\n".join(problems)


#: Bad parameters (tests/fmu/test_errors.py's table, a sample of each kind) and the slave's message.
BAD_PARAMETERS = [
    ("WallMoPlant", "payload", 0.0, "payload = 0.0 kg is outside the allowed range [40, 130] kg"),
    ("WallMoPlant", "q2_0", 0.5, "q2_0 = 0.5 m is outside the allowed range [0.702, 1.202] m"),
    ("WallMoPlant", "h_int", 0.0, "h_int = 0.0 s is outside the allowed range [1e-06, 0.002] s"),
    ("WallMoController", "strategy", 9, "strategy = 9 is outside the allowed range [0, "),
    ("WallMoController", "Kp_theta", math.inf, "Kp_theta = inf 1/s is not a finite number"),
    ("WallMoJoystick", "scenario", 9, "scenario = 9 is outside the allowed range [0, 5]"),
]


@pytest.mark.parametrize("model, name, value, text", BAD_PARAMETERS)
def test_portable_fmu_refuses_a_bad_parameter_under_wine_as_on_linux(built_portable, bare_wine, hosts, tmp_path,
                                                                     model, name, value, text):
    """A bad parameter: fmi2ExitInitializationMode returns fmi2Error with the slave's message,
    from the win64 binary under wine exactly as from the linux64 one, and no step is taken."""
    linux_host, windows_host = hosts
    plan = host.alone_plan(model, built_portable[model], tmp_path / "fmu", tmp_path / "plan.txt", steps=2,
                           logging=True)
    m = host.Model(built_portable[model], tmp_path / "fmu")
    shown = repr(float(value)) if m.vars[name].type == "Real" else str(int(value))
    plan.write_text(plan.read_text() + f"param a {m.ref(name)} {shown}\n")
    linux = host.run(linux_host, plan, tmp_path / "linux.csv", cwd=tmp_path)
    windows = run_windows(bare_wine, windows_host, plan, tmp_path / "windows.csv", cwd=tmp_path)
    refused = f"{model}: fmi2ExitInitializationMode returned status 3"
    for p in (linux, windows):
        assert p.returncode == 2 and refused in p.stderr and text in p.stderr, p.stderr[-3000:]
        assert "fmi2DoStep" not in p.stderr
    assert started_bundled(windows.stderr, tmp_path / "fmu"), windows.stderr[-2000:]


def test_wallmo_python_library_wins_over_the_bundled_runtime_under_wine(built_portable, bare_wine, hosts, tmp_path):
    """WALLMO_PYTHON_LIBRARY names another CPython DLL (the embeddable package's, outside the
    FMU): the front end starts that one, not the one it bundles, and the result is the same."""
    _, windows_host = hosts
    chosen = winelib.embeddable_python()
    model = "WallMoJoystick"
    plan = host.alone_plan(model, built_portable[model], tmp_path / "fmu", tmp_path / "plan.txt", logging=True)
    run = run_windows(bare_wine, windows_host, plan, tmp_path / "windows.csv", cwd=tmp_path,
                      env={fmi_status.PYTHON_ENV: winelib.windows_path(chosen)})
    assert run.returncode == 0, (run.returncode, run.stderr[-4000:])
    assert f"started CPython 3.11.9 ({winelib.windows_path(chosen)})" in run.stderr, run.stderr[-2000:]
    assert not started_bundled(run.stderr, tmp_path / "fmu")
    matches_reference(model, tmp_path / "windows.csv")


def test_a_host_that_runs_its_own_cpython_keeps_it_under_wine(built_portable, bare_wine, hosts, tmp_path):
    """A host that embeds a CPython of its own (here the embeddable package's, outside the FMU)
    and has started it: the FMU runs in that interpreter, loads no second one, and gives its
    reference result."""
    _, windows_host = hosts
    own = winelib.embeddable_python()
    model = "WallMoJoystick"
    plan = host.alone_plan(model, built_portable[model], tmp_path / "fmu", tmp_path / "plan.txt", logging=True)
    wplan = winelib.windows_plan(plan, plan.with_suffix(".windows.txt"))
    run = bare_wine.run(winelib.windows_path(windows_host), "--python", winelib.windows_path(own),
                        winelib.windows_path(wplan), winelib.windows_path(tmp_path / "windows.csv"), cwd=tmp_path,
                        env=winelib.WINDOWS_AS_SHIPPED)
    assert run.returncode == 0, (run.returncode, run.stderr[-4000:])
    assert "host started CPython 3.11.9" in run.stderr, run.stderr[-2000:]
    assert f"running in the CPython 3.11.9 already started in this process ({winelib.windows_path(own)})" \
        in run.stderr, run.stderr[-2000:]
    assert "started CPython 3.11.9 (" not in run.stderr.replace("host started CPython", "")
    matches_reference(model, tmp_path / "windows.csv")
