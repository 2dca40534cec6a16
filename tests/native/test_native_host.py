"""The FMUs in a native FMI host (tests/native/wallmo_host.c), in a clean environment.

The host is a C program compiled here with the build's compiler; it is run as
``env -i wallmo_host ...`` (no PYTHONPATH, no venv on PATH, nothing of the test's
environment) in a working folder outside the project, so each FMU has to find a Python
by itself (wallmo_fmi2_status.c).  The FMUs are unzipped by the tests (zipfile).
"""
from __future__ import annotations

import glob
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy.util import read_csv

from wallmo.system import fmu_build
from wallmo.system.ssp import format as ssp_module
from tests.fmu.test_reference import _close
from tests.native import host
from wallmo.system.fmu_build import fmi_status
from wallmo.system.export import reference
from wallmo.system.masters.run import run_fmpy

MODELS = tuple(fmu_build.SLAVES)
STRATEGIES = ("nominal", "paper", "robust")


@pytest.fixture(scope="module")
def native_host(tmp_path_factory) -> Path:
    return host.compile_host(tmp_path_factory.mktemp("native_host") / "wallmo_host")


def max_diff(got: np.ndarray, want: np.ndarray) -> float:
    """Largest absolute difference over the columns of ``want`` (which ``got`` must have)."""
    assert set(want.dtype.names) <= set(got.dtype.names), (got.dtype.names, want.dtype.names)
    assert len(got) == len(want)
    return max(float(np.max(np.abs(got[n].astype(float) - want[n].astype(float)))) for n in want.dtype.names)


def matches_reference(model: str, csv: Path) -> None:
    """The host's result equals the FMU's reference result, compared as
    tests/fmu/test_reference.py compares fmpy's (floats within 1e-9 relative, others exactly)."""
    ref = read_csv(str(reference.reference_path(fmu_build.ROOT, model)))
    got = read_csv(str(csv))
    assert set(got.dtype.names) == set(ref.dtype.names) and len(got) == len(ref)
    assert not _close(ref, got), (model, _close(ref, got))


def fatal_lines(stderr: str) -> list[str]:
    return [line for line in stderr.splitlines() if line.startswith("[Fatal]")]


@pytest.mark.parametrize("model", MODELS)
def test_each_fmu_alone_reproduces_its_reference_in_a_clean_environment(built, native_host, tmp_path, model):
    """The documented input fmus/<name>/<Model>_in.csv gives <Model>_ref.csv; the FMU starts
    the Python that built it, as recorded in the FMU (the clean environment names none)."""
    plan = host.alone_plan(model, built[model], tmp_path / model, tmp_path / "plan.txt", logging=True)
    p = host.run(native_host, plan, tmp_path / "out.csv", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    matches_reference(model, tmp_path / "out.csv")
    recorded = fmi_status.build_python_library()
    assert recorded is not None
    assert f"started CPython {'.'.join(map(str, sys.version_info[:3]))} ({recorded})" in p.stderr


@pytest.mark.parametrize("scenario, strategy", [("install", s) for s in STRATEGIES] + [("lift", "robust")])
def test_ssp_coupled_as_the_ssd_connects_them_agrees_with_fmpy(built, native_host, tmp_path, scenario, strategy):
    """The three FMUs, connected as WallMo.ssp's SSD says, stepped Jacobi-style at 1 ms through
    the install scenario (the run's parameters as fmpy's parameter_set): every result field
    within 1e-9 of fmpy's run of WallMo.ssp.  The install scenario stays within the drives'
    limits, so its three strategies give the same result; the robust lift, which saturates,
    shows that the strategy and the scenario's parameters reach the FMUs."""
    plan = host.ssp_plan(built["ssp"], scenario, strategy, tmp_path, tmp_path / "plan.txt")
    p = host.run(native_host, plan, tmp_path / "out.csv", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    fm = run_fmpy(built["ssp"], scenario, strategy)
    got = read_csv(str(tmp_path / "out.csv"))
    # wallmo writes fmpy's times rounded to the step's decimals, the host its float sums
    assert len(got) == len(fm.data) and np.max(np.abs(got["time"] - fm.data["time"])) <= 1e-12
    assert max_diff(got, fm.data) <= 1e-9


def test_three_fmus_step_from_three_threads_at_once(built, native_host, tmp_path):
    """Each FMU loaded, instantiated and stepped in its own thread, all started together (so
    the first instantiations race to start Python, and one does): each reproduces its
    reference."""
    args = []
    for model in MODELS:
        plan = host.alone_plan(model, built[model], tmp_path / model, tmp_path / f"{model}.plan", logging=True)
        args += [plan, tmp_path / f"{model}.csv"]
    p = host.run(native_host, "--threads", *args, cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert p.stderr.count("started CPython") == 1, p.stderr          # one of them started it
    assert p.stderr.count("running in the CPython") == 2, p.stderr
    for model in MODELS:
        matches_reference(model, tmp_path / f"{model}.csv")


def test_instantiate_free_and_unload_100_times_in_one_process(built, native_host, tmp_path):
    """dlopen, instantiate, 5 steps, free, dlclose, 100 times over: every run gives the same
    result (the host checks), the front end is unmapped after each dlclose, the process
    exits 0."""
    model = "WallMoPlant"
    plan = host.alone_plan(model, built[model], tmp_path / model, tmp_path / "plan.txt", steps=5)
    p = host.run(native_host, "--repeat", "100", plan, tmp_path / "out.csv", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert "100 runs, 0 binaries still loaded after dlclose" in p.stderr
    ref = read_csv(str(reference.reference_path(fmu_build.ROOT, model)))[:6]
    assert max_diff(read_csv(str(tmp_path / "out.csv")), ref) <= 1e-12


def test_a_python_library_that_cannot_be_loaded_gives_one_clear_message(built, native_host, tmp_path):
    """WALLMO_PYTHON_LIBRARY is the only library tried when set: naming nothing gives NULL
    from fmi2Instantiate and one message through the host's logger, no crash."""
    plan = host.alone_plan("WallMoJoystick", built["WallMoJoystick"], tmp_path / "fmu", tmp_path / "plan.txt")
    missing = tmp_path / "no-such-python" / "libpython3.12.so.1.0"
    p = host.run(native_host, plan, tmp_path / "out.csv", cwd=tmp_path, env={fmi_status.PYTHON_ENV: missing})
    assert p.returncode == 2, p.stderr                # NULL from fmi2Instantiate, not a signal
    assert "fmi2Instantiate returned NULL" in p.stderr
    (line,) = fatal_lines(p.stderr)
    assert f"cannot use the CPython shared library that {fmi_status.PYTHON_ENV} names" in line
    assert str(missing) in line and "unset it" in line


def test_no_python_anywhere_gives_one_clear_message(built, native_host, tmp_path):
    """No Python in the host, none named, the recorded one gone (the FMU moved to another
    machine) and none the loader finds (hidden in a private mount namespace): NULL from
    fmi2Instantiate and one message that says what was looked for and what to do."""
    if not host.can_hide():
        pytest.skip("needs `unshare -rm` (a private mount namespace) to hide the machine's Pythons")
    plan = host.alone_plan("WallMoJoystick", built["WallMoJoystick"], tmp_path / "fmu", tmp_path / "plan.txt")
    gone = "/opt/build-machine/lib/libpython3.11.so.1.0"
    (tmp_path / "fmu" / fmi_status.RECORDED_PYTHON).write_text(gone + "\n")
    p = host.run_hidden(native_host, plan, tmp_path / "o.csv", cwd=tmp_path, hide=host.machine_pythons())
    assert p.returncode == 2, p.stderr
    (line,) = fatal_lines(p.stderr)
    for text in ("found no CPython 3.10 or newer shared library", f"{fmi_status.PYTHON_ENV} is not set",
                 gone, "libpython3.20.so.1.0 down to libpython3.10.so.1.0", "libpython3.so",
                 "apt-get install libpython3", f"set {fmi_status.PYTHON_ENV} to the path of one"):
        assert text in line, (text, line)


def _pythons_without_numpy() -> list[str]:
    """CPython 3.10+ shared libraries on this machine whose Python has no numpy."""
    found = []
    for lib in sorted(set(glob.glob("/root/.pyenv/versions/*/lib/libpython3.*.so.1.0")
                          + glob.glob("/usr/lib/x86_64-linux-gnu/libpython3.*.so.1.0")
                          + glob.glob("/usr/local/lib/libpython3.*.so.1.0"))):
        m = re.search(r"libpython3\.(\d+)\.so\.1\.0$", lib)
        if m is None:
            continue
        exe = Path(lib).parent.parent / "bin" / f"python3.{m.group(1)}"
        if lib.startswith("/usr/lib/"):
            exe = Path(f"/usr/bin/python3.{m.group(1)}")
        if int(m.group(1)) < 10 or not exe.is_file():
            continue
        if subprocess.run([str(exe), "-c", "import numpy"], capture_output=True).returncode != 0:
            found.append(lib)
    return found


PYTHONS_WITHOUT_NUMPY = _pythons_without_numpy()


@pytest.mark.parametrize("library", PYTHONS_WITHOUT_NUMPY or [
    pytest.param(None, marks=pytest.mark.skip(reason="no CPython 3.10+ without numpy on this machine"))])
def test_each_fmu_runs_on_a_python_without_numpy(built, native_host, tmp_path, library):
    """WALLMO_PYTHON_LIBRARY names a Python that has only its standard library (most system
    Pythons): it is the one started, and each FMU reproduces its reference result."""
    for model in MODELS:
        plan = host.alone_plan(model, built[model], tmp_path / model, tmp_path / f"{model}.plan", logging=True)
        p = host.run(native_host, plan, tmp_path / f"{model}.csv", cwd=tmp_path,
                     env={fmi_status.PYTHON_ENV: library})
        minor = re.search(r"libpython3\.(\d+)", library).group(1)
        assert f"started CPython 3.{minor}." in p.stderr and f"({library})" in p.stderr, p.stderr
        assert p.returncode == 0, p.stderr
        matches_reference(model, tmp_path / f"{model}.csv")


def test_in_a_python_host_the_fmu_uses_that_interpreter(built, tmp_path, capfd):
    """In fmpy's process (a Python host) the front end starts no Python of its own."""
    host.instantiate_in_fmpy(built["WallMoJoystick"], tmp_path / "fmu")
    out = capfd.readouterr().out
    assert f"running in the CPython {'.'.join(map(str, sys.version_info[:3]))} already started" in out, out
    assert "started CPython" not in out


def test_c_and_python_agree_on_names():
    """The names the front end and the build share are spelt the same in both."""
    c = fmu_build.FMI_STATUS_SRC.read_text()
    assert f'#define INNER_SUFFIX "{fmi_status.INNER_SUFFIX}"' in c
    assert f'#define RECORDED_PYTHON "{fmi_status.RECORDED_PYTHON}"' in c
    assert f'#define PYTHON_ENV "{fmi_status.PYTHON_ENV}"' in c


@pytest.mark.parametrize("model", MODELS)
def test_each_fmu_records_the_python_that_built_it(built, model):
    entries = ssp_module.read_zip(built[model])
    assert entries[fmi_status.RECORDED_PYTHON].decode() == f"{fmi_status.build_python_library()}\n"
