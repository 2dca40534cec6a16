"""The portable FMUs on Linux with no Python on the machine: each carries its own CPython.

The native test host (wallmo_host.c) runs them as ``env -i wallmo_host ...`` in a private
mount namespace in which every CPython shared library of the machine, and the system's
libstdc++, libgcc_s and zlib, are /dev/null: the FMUs can only run on what they carry
(binaries/linux64/runtime).  These are long tests: the portable build compiles the Windows
front end with zig (minutes the first time on a machine).
"""
from __future__ import annotations

import getpass
import os
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy.util import read_csv

from tests.native import host
from tests.native.test_native_host import fatal_lines, max_diff
from wallmo.system.fmu_build import fmi_status
from wallmo.system import fmu_build
from wallmo.system.export import reference
from wallmo.system.fmu_build import runtime_linux, runtime_linux_stdlib
from wallmo.system.masters.run import run_fmpy

MODELS = tuple(fmu_build.SLAVES)
STRATEGIES = ("nominal", "paper", "robust")
#: The note of an FMU that started its own runtime (the version is the build's).
OWN = "the FMU's own, isolated from the environment"
VERSION = ".".join(map(str, sys.version_info[:3]))

needs_hiding = pytest.mark.skipif(not host.can_hide(), reason="needs `unshare -rm` to hide the machine's Pythons")


@pytest.fixture(scope="module")
def native_host(tmp_path_factory) -> Path:
    return host.compile_host(tmp_path_factory.mktemp("native_host") / "wallmo_host")


def hidden() -> list[str]:
    """What the runs without Python hide: every libpython, and the system's copies of the
    libraries the runtime carries in deps/ (so that those are the ones used)."""
    return host.machine_pythons() + host.system_libraries("libstdc++.so.6", "libgcc_s.so.1", "libz.so.1")


def equals_reference(model: str, csv: Path) -> None:
    """The host's result is the FMU's reference result, bit for bit."""
    ref = read_csv(str(reference.reference_path(fmu_build.ROOT, model)))
    got = read_csv(str(csv))
    assert set(got.dtype.names) == set(ref.dtype.names) and len(got) == len(ref)
    for name in ref.dtype.names:
        assert np.array_equal(got[name], ref[name]), (model, name)


def test_the_runtime_needs_only_what_it_carries_and_glibc():
    """The ELF reader the cut relies on agrees with the dynamic loader: libpython needs only
    glibc's libraries, pythonfmu's library libstdc++ and libgcc_s too."""
    library = fmi_status.build_python_library()
    if library is None:
        pytest.skip("this Python is a static build: it has no shared library to bundle or to read")
    assert set(runtime_linux_stdlib.needed_libraries(library)) <= runtime_linux_stdlib.GLIBC_LIBRARIES
    assert {"libstdc++.so.6", "libgcc_s.so.1"} <= set(runtime_linux_stdlib.needed_libraries(runtime_linux.pythonfmu_library()))
    assert {"libstdc++.so.6", "libgcc_s.so.1"} <= set(runtime_linux.dependencies([runtime_linux.pythonfmu_library()]))


@pytest.mark.long
@needs_hiding
@pytest.mark.parametrize("model", MODELS)
def test_each_portable_fmu_alone_with_no_python_on_the_machine(built_portable, native_host, tmp_path, model):
    """Every libpython hidden, env -i: each FMU starts its own CPython and reproduces its
    reference result bit for bit."""
    plan = host.alone_plan(model, built_portable[model], tmp_path / model, tmp_path / "plan.txt", logging=True)
    p = host.run_hidden(native_host, plan, tmp_path / "out.csv", cwd=tmp_path, hide=hidden())
    assert p.returncode == 0, p.stderr
    own = tmp_path / model / fmi_status.LINUX_RUNTIME / f"libpython{sys.version_info.major}.{sys.version_info.minor}.so.1.0"
    assert f"started CPython {VERSION} ({own}), {OWN}" in p.stderr, p.stderr
    equals_reference(model, tmp_path / "out.csv")


@pytest.mark.long
@needs_hiding
@pytest.mark.parametrize("scenario, strategy", [("install", "nominal"), ("lift", "robust")])
def test_portable_ssp_coupled_with_no_python_agrees_with_fmpy(built_portable, native_host, tmp_path, scenario,
                                                               strategy):
    """The three portable FMUs coupled as the SSD connects them, with no Python on the
    machine: every result field within 1e-12 of fmpy's run of the same SSP."""
    plan = host.ssp_plan(built_portable["ssp"], scenario, strategy, tmp_path, tmp_path / "plan.txt", logging=True)
    p = host.run_hidden(native_host, plan, tmp_path / "out.csv", cwd=tmp_path, hide=hidden())
    assert p.returncode == 0, p.stderr
    assert p.stderr.count(OWN) == 1 and p.stderr.count("running in the CPython") == 2, p.stderr
    fm = run_fmpy(built_portable["ssp"], scenario, strategy)
    got = read_csv(str(tmp_path / "out.csv"))
    assert len(got) == len(fm.data) and np.max(np.abs(got["time"] - fm.data["time"])) <= 1e-12
    assert max_diff(got, fm.data) <= 1e-12


@pytest.mark.long
@needs_hiding
def test_three_portable_fmus_from_three_threads_with_no_python(built_portable, native_host, tmp_path):
    """Each FMU in its own thread, all started at once, each with its own copy of CPython:
    one of them starts its copy, the other two run in it (never a second interpreter)."""
    args = []
    for model in MODELS:
        plan = host.alone_plan(model, built_portable[model], tmp_path / model, tmp_path / f"{model}.plan",
                               logging=True)
        args += [plan, tmp_path / f"{model}.csv"]
    p = host.run_hidden(native_host, "--threads", *args, cwd=tmp_path, hide=hidden())
    assert p.returncode == 0, p.stderr
    assert p.stderr.count(f"started CPython {VERSION}") == 1 and p.stderr.count(OWN) == 1, p.stderr
    assert p.stderr.count("running in the CPython") == 2, p.stderr
    for model in MODELS:
        equals_reference(model, tmp_path / f"{model}.csv")


@pytest.mark.long
@needs_hiding
def test_portable_fmu_loaded_and_unloaded_100_times_with_no_python(built_portable, native_host, tmp_path):
    """dlopen, instantiate, 5 steps, free, dlclose, 100 times: the same result each time, the
    front end unmapped after each dlclose, exit 0."""
    model = "WallMoPlant"
    plan = host.alone_plan(model, built_portable[model], tmp_path / model, tmp_path / "plan.txt", steps=5)
    p = host.run_hidden(native_host, "--repeat", "100", plan, tmp_path / "out.csv", cwd=tmp_path, hide=hidden())
    assert p.returncode == 0, p.stderr
    assert "100 runs, 0 binaries still loaded after dlclose" in p.stderr
    ref = read_csv(str(reference.reference_path(fmu_build.ROOT, model)))[:6]
    got = read_csv(str(tmp_path / "out.csv"))
    assert all(np.array_equal(got[n], ref[n]) for n in ref.dtype.names)


@pytest.mark.long
@needs_hiding
@pytest.mark.parametrize("model", MODELS)
def test_the_fmi_state_table_with_no_python(built_portable, tmp_path, model):
    """Every FMI function in every state (tests/native/fmi_states_host.c), with no Python on
    the machine: the same statuses, messages and states as the table wants (FMU states got,
    set, serialized and read back in the bundled runtime)."""
    from tests.native import test_fmi_states_native as states

    states_host = states.compile_host(tmp_path / "fmi_states_host")
    plan = states.plan(built_portable[model], tmp_path / "fmu", tmp_path / "plan.txt")
    p = host.run_hidden(states_host, plan, cwd=tmp_path, hide=hidden())
    assert p.returncode == 0, (p.stderr[-3000:], p.stdout[-3000:])
    wrong = states.table_problems(states.parse(p.stdout))
    assert not wrong, "\n".join(wrong)


@pytest.mark.long
@needs_hiding
def test_a_hostile_python_environment_does_not_reach_the_bundled_runtime(built_portable, native_host, tmp_path):
    """PYTHONHOME names another CPython's installation, PYTHONPATH a folder whose json,
    encodings and sitecustomize modules fail, the user's site-packages (HOME) a usercustomize
    that fails: the FMU's own CPython sees none of it and the result is the reference."""
    bad = tmp_path / "bad"
    user_site = tmp_path / "home" / ".local" / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}" \
        / "site-packages"
    for folder in (bad, bad / "encodings", user_site):
        folder.mkdir(parents=True)
    for file in (bad / "json.py", bad / "encodings" / "__init__.py", bad / "sitecustomize.py",
                 user_site / "usercustomize.py"):
        file.write_text("raise SystemExit('the host environment reached the FMU')\n")
    other = sorted(p for p in Path("/root/.pyenv/versions").glob("3.*") if p.name != VERSION)
    env = {"PYTHONHOME": str(other[-1] if other else bad), "PYTHONPATH": str(bad), "HOME": str(tmp_path / "home"),
           "PYTHONSTARTUP": str(bad / "json.py"), "PYTHONNOUSERSITE": ""}
    model = "WallMoController"
    plan = host.alone_plan(model, built_portable[model], tmp_path / model, tmp_path / "plan.txt", logging=True)
    p = host.run_hidden(native_host, plan, tmp_path / "out.csv", cwd=tmp_path, hide=hidden(), env=env)
    assert p.returncode == 0, p.stderr
    assert OWN in p.stderr and "reached the FMU" not in p.stderr, p.stderr
    equals_reference(model, tmp_path / "out.csv")


def _machine_library(minor: int) -> Path | None:
    """A CPython 3.<minor> shared library of this machine (host.machine_pythons), None if none."""
    found = [p for p in host.machine_pythons() if p.endswith(f"/libpython3.{minor}.so.1.0")]
    return Path(found[-1]) if found else None


@pytest.mark.long
def test_a_host_with_a_private_newer_python_runs_the_fmu_in_it(built_portable, native_host, tmp_path):
    """A host that loaded and started another CPython (3.12) with RTLD_LOCAL, invisible to the
    FMU's symbol lookups: the FMU runs in that interpreter (made global), not in a second one of
    its own, and reproduces its reference."""
    library = _machine_library(12) if sys.version_info[:2] != (3, 12) else _machine_library(13)
    if library is None:
        pytest.skip("needs a second CPython 3.10+ shared library (3.12, or 3.13 beside a 3.12 build); "
                    "host.machine_pythons() finds none on this machine")
    model = "WallMoJoystick"
    plan = host.alone_plan(model, built_portable[model], tmp_path / model, tmp_path / "plan.txt", logging=True)
    p = host.run(native_host, "--private-python", library, plan, tmp_path / "out.csv", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert f"already started in this process ({library})" in p.stderr and OWN not in p.stderr, p.stderr
    equals_reference(model, tmp_path / "out.csv")


@pytest.mark.long
def test_a_host_with_a_private_older_python_gets_one_clear_message(built_portable, native_host, tmp_path):
    """The same with a CPython older than the FMUs need (3.9): NULL from fmi2Instantiate and
    one message naming it, no second interpreter, no crash."""
    library = _machine_library(9)
    if library is None:
        pytest.skip("needs a CPython 3.9 shared library; host.machine_pythons() finds none on this machine")
    model = "WallMoJoystick"
    plan = host.alone_plan(model, built_portable[model], tmp_path / model, tmp_path / "plan.txt")
    p = host.run(native_host, "--private-python", library, plan, tmp_path / "out.csv", cwd=tmp_path)
    assert p.returncode == 2, p.stderr
    (line,) = fatal_lines(p.stderr)
    assert f"this process has loaded {library} privately" in line and "older than 3.10" in line, line


@pytest.mark.long
def test_python_hosts_use_their_own_interpreter_and_give_the_same_bits(built, built_portable, tmp_path, capfd):
    """fmpy (and libcosim, if installed) load the portable FMUs into their own Python process:
    the FMUs run in that interpreter, and every scenario and strategy gives bit for bit the
    result of the default (tool-coupling) build."""
    host.instantiate_in_fmpy(built_portable["WallMoJoystick"], tmp_path / "fmu")
    out = capfd.readouterr().out
    assert f"running in the CPython {VERSION} already started" in out and OWN not in out, out
    masters = [run_fmpy]
    try:
        from wallmo.system.masters.cosim_libcosim import run_libcosim
        import libcosimpy  # noqa: F401
        masters.append(run_libcosim)
    except ImportError:
        pass
    for master in masters:
        for scenario in ("lift", "slide", "move", "install"):
            for strategy in STRATEGIES:
                a = master(built["ssp"], scenario, strategy).data
                b = master(built_portable["ssp"], scenario, strategy).data
                assert a.dtype == b.dtype and len(a) == len(b)
                for name in a.dtype.names:
                    assert np.array_equal(a[name], b[name]), (master.__name__, scenario, strategy, name)


def build_machine_strings() -> dict[str, bytes]:
    """What would give the build machine away: its home, the build Python's installation,
    the checkout, the folder CPython was compiled in, the user's name as a path component."""
    user = getpass.getuser()
    found = {"home": str(Path.home()), "sys.prefix": sys.prefix, "sys.base_prefix": sys.base_prefix,
             "checkout": str(fmu_build.ROOT), "user": f"/{user}/",
             "build folder": sysconfig.get_config_var("abs_builddir") or "", "venv": os.path.dirname(sys.executable)}
    return {what: text.encode() for what, text in found.items() if len(text) > 1}


@pytest.mark.long
@pytest.mark.parametrize("model", MODELS)
def test_nothing_of_the_build_machine_is_in_a_portable_fmu(built_portable, model):
    """No path of the build machine and no user name in any byte of the FMU (every entry
    unzipped: binaries, runtime, resources), and no recorded build Python."""
    with zipfile.ZipFile(built_portable[model]) as z:
        names = z.namelist()
        assert fmi_status.RECORDED_PYTHON not in names
        for name in names:
            data = z.read(name)
            for what, text in build_machine_strings().items():
                assert text not in data, (name, what, text)


@pytest.mark.long
@pytest.mark.parametrize("model", MODELS)
def test_each_portable_fmu_carries_the_runtime_and_its_licence_within_10_mb(built_portable, model):
    size = built_portable[model].stat().st_size
    assert size <= 10 * 2**20, size
    with zipfile.ZipFile(built_portable[model]) as z:
        names = set(z.namelist())
    assert runtime_linux.LICENSE_ENTRY in names
    assert f"{fmi_status.LINUX_RUNTIME}/{runtime_linux.zip_name()}" in names
    assert f"{fmi_status.LINUX_RUNTIME}/deps/libstdc++.so.6" in names


def test_the_default_build_carries_no_runtime_and_never_makes_one(built, monkeypatch):
    """`wallmo run`'s build pays nothing for the portable one: its FMUs carry no runtime, and
    their input hash does not ask for one."""
    for model in MODELS:
        with zipfile.ZipFile(built[model]) as z:
            assert not [n for n in z.namelist() if n.startswith(fmi_status.LINUX_RUNTIME)]

    def refuse() -> str:
        raise AssertionError("the default build asked for the bundled runtime")

    monkeypatch.setattr(runtime_linux, "identity", refuse)
    monkeypatch.setattr(runtime_linux, "entries", refuse)
    fmu_build.fmu_inputs_hash("WallMoPlant")


_RUNTIME_HASH = """
import hashlib
from wallmo.system.fmu_build import runtime_linux
h = hashlib.sha256()
for name, data in sorted(runtime_linux.entries().items()):
    h.update(name.encode() + b"\\0" + hashlib.sha256(data).digest())
print(h.hexdigest())
"""


@pytest.mark.long
def test_the_runtime_is_the_same_bytes_from_two_processes():
    """Made twice, in two fresh processes (the .pyc and the stripped libraries included):
    the same entries, byte for byte."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(fmu_build.ROOT / "src"), str(fmu_build.ROOT)])}
    runs = [subprocess.run([sys.executable, "-c", _RUNTIME_HASH], capture_output=True, text=True, env=env,
                           check=True).stdout for _ in range(2)]
    assert runs[0] == runs[1] and len(runs[0].strip()) == 64
