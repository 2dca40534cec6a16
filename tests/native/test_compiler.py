"""The build needs no system C compiler: without one it compiles the front end with zig's clang
(the ``ziglang`` package), and the FMUs still work and stay deterministic."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from wallmo.system import fmu_build
from wallmo.system.ssp import format as ssp_module
from tests.native import host
from tests.native.test_native_host import MODELS, matches_reference
from wallmo.system.fmu_build import fmi_status

pytest.importorskip("ziglang")

#: Built in a fresh interpreter whose PATH has no C compiler (nor anything else).
BUILD = """
import sys
from pathlib import Path
from wallmo.system import fmu_build
from tests.native import host
from wallmo.system.fmu_build import fmi_status
out = Path(sys.argv[1])
print(fmi_status.compiler())
print(fmi_status.compiler_id())
fmu_build.build_all(out / "a", sync_sources=False)
fmu_build.build_all(out / "b", force=True, sync_sources=False)
host.compile_host(out / "wallmo_host")
"""


def test_without_a_system_compiler_the_build_uses_zig(built, tmp_path):
    empty = tmp_path / "empty-bin"
    empty.mkdir()
    env = {**os.environ, "PATH": str(empty)}
    p = subprocess.run([sys.executable, "-c", BUILD, str(tmp_path)], cwd=fmu_build.ROOT, env=env,
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stdout + p.stderr
    cc, cid = p.stdout.splitlines()[:2]
    assert "'-m', 'ziglang', 'cc'" in cc
    assert cid.startswith("zig 0.") and f"-target {fmi_status.ZIG_TARGET}" in cid
    for model in MODELS:
        a = (tmp_path / "a" / f"{model}.fmu").read_bytes()
        assert a == (tmp_path / "b" / f"{model}.fmu").read_bytes()      # deterministic
        zig_front = ssp_module.read_zip(tmp_path / "a" / f"{model}.fmu")[f"binaries/linux64/{model}.so"]
        cc_front = ssp_module.read_zip(built[model])[f"binaries/linux64/{model}.so"]
        assert zig_front != cc_front or fmi_status.compiler() is None   # another compiler made it
        plan = host.alone_plan(model, tmp_path / "a" / f"{model}.fmu", tmp_path / "u" / model,
                               tmp_path / f"{model}.plan")
        run = host.run(tmp_path / "wallmo_host", plan, tmp_path / f"{model}.csv", cwd=tmp_path)
        assert run.returncode == 0, run.stderr
        matches_reference(model, tmp_path / f"{model}.csv")


def test_compiler_prefers_the_system_cc_then_zig(monkeypatch, built):
    import importlib.util
    import shutil

    monkeypatch.setattr(shutil, "which", lambda name: f"/usr/bin/{name}" if name == "cc" else None)
    assert fmi_status.compiler() == ["/usr/bin/cc"]
    monkeypatch.setattr(shutil, "which", lambda name: None)
    assert fmi_status.compiler() == [sys.executable, "-m", "ziglang", "cc", "-target", fmi_status.ZIG_TARGET]
    monkeypatch.setattr(importlib.util, "find_spec", lambda name: None)
    assert fmi_status.compiler() is None
    with pytest.raises(RuntimeError, match="no C compiler .* pip install ziglang"):
        fmi_status.compile_library(fmu_build.FMI_STATUS_SRC,
                                   ssp_module.read_zip(built["WallMoPlant"])["modelDescription.xml"])


def test_the_recorded_python_is_the_building_interpreters_shared_library():
    lib = fmi_status.build_python_library()
    assert lib is not None and lib.is_file() and lib.name.startswith("libpython3")
    assert Path(sys.base_prefix) in lib.parents or lib.parent.name.endswith("-linux-gnu")


def test_without_zig_the_windows_binary_stays_pythonfmus_and_the_build_says_so(monkeypatch, capsys, tmp_path):
    """No compiler for Windows: each FMU keeps pythonfmu's own DLL as binaries/win64/<model>.dll
    (nothing named <model>_pythonfmu.dll), and the build says so in one line, once."""
    import pythonfmu

    from wallmo.system.fmu_build import incremental

    monkeypatch.setattr(fmi_status, "windows_compiler", lambda: None)
    incremental._say_once.cache_clear()
    pythonfmu_dll = (Path(pythonfmu.__file__).parent / "resources" / "binaries" / "win64"
                     / "pythonfmu-export.dll").read_bytes()
    for model in ("WallMoJoystick", "WallMoController"):
        entries = ssp_module.read_zip(fmu_build.build_fmu(model, tmp_path, force=True, windows=True))
        assert entries[f"binaries/win64/{model}.dll"] == pythonfmu_dll
        assert f"binaries/win64/{model}{fmi_status.INNER_SUFFIX_WIN64}" not in entries
        assert f"binaries/linux64/{model}{fmi_status.INNER_SUFFIX}" in entries   # Linux is wrapped still
    assert capsys.readouterr().err.splitlines() == [fmi_status.no_windows_compiler_line()]
    incremental._say_once.cache_clear()


def test_the_default_build_keeps_pythonfmus_dll_for_windows(built):
    """A build for wallmo's own runs (``wallmo run``, the test suite) never pays for zig's Windows
    compile: binaries/win64 is pythonfmu's DLL as it came."""
    import pythonfmu

    pythonfmu_dll = (Path(pythonfmu.__file__).parent / "resources" / "binaries" / "win64"
                     / "pythonfmu-export.dll").read_bytes()
    for model in MODELS:
        entries = ssp_module.read_zip(built[model])
        assert entries[f"binaries/win64/{model}.dll"] == pythonfmu_dll
        assert f"binaries/win64/{model}{fmi_status.INNER_SUFFIX_WIN64}" not in entries


@pytest.mark.long          # zig's first Windows compile in a new environment: minutes
def test_the_fmus_ship_the_front_end_for_windows(built_windows):
    """A build with ``windows``: binaries/win64/<model>.dll is the front end (a DLL that knows
    WALLMO_PYTHON_LIBRARY and names pythonfmu's DLL beside it), and pythonfmu's own DLL is
    <model>_pythonfmu.dll."""
    import pythonfmu

    pythonfmu_dll = (Path(pythonfmu.__file__).parent / "resources" / "binaries" / "win64"
                     / "pythonfmu-export.dll").read_bytes()
    for model in MODELS:
        entries = ssp_module.read_zip(built_windows[model])
        front = entries[f"binaries/win64/{model}.dll"]
        inner = entries[f"binaries/win64/{model}{fmi_status.INNER_SUFFIX_WIN64}"]
        assert inner == pythonfmu_dll and front[:2] == b"MZ"
        assert fmi_status.INNER_SUFFIX_WIN64.encode() in front and fmi_status.PYTHON_ENV.encode() in front
