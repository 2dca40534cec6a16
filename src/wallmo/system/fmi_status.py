"""The FMUs' FMI status front end: a small C library in front of pythonfmu's (Linux).

pythonfmu 0.7.0's export library maps a slave's ``do_step`` returning False to
fmi2Discard and any Python exception to fmi2Fatal; it has no way to return
fmi2Error (PySlaveInstance::handle_py_exception throws pythonfmu::fatal_error,
which fmi2.cpp turns into fmi2Fatal; its fmi2Error branch only catches C++
exceptions the Python side cannot raise).  ``fmus/common/wallmo_fmi2_status.c``
forwards every FMI call to pythonfmu's library and returns fmi2Error from a call
during which the slave logged an error (see that file).  :func:`wrap_binaries`
puts it in an FMU as ``binaries/linux64/<model>.so`` with pythonfmu's library
renamed ``<model>_pythonfmu.so``.

The build is deterministic on a given compiler: fixed flags, no debug
information, a relative source name; :func:`compiler_id` is part of the FMU's
input hash.  The FMI headers are fmpy's copies of the standard ones.  Windows
binaries are left as pythonfmu made them (there bad inputs give fmi2Discard).
"""
from __future__ import annotations

import functools
import shutil
import subprocess
import tempfile
from pathlib import Path

#: Compiler flags of the front end (C99, position independent, only the fmi2* symbols exported).
CFLAGS = ("-std=c99", "-O2", "-Wall", "-Wextra", "-fPIC", "-shared", "-fvisibility=hidden")
LIBS = ("-ldl", "-lpthread")
#: Suffix of pythonfmu's library next to the front end (must match INNER_SUFFIX in the C file).
INNER_SUFFIX = "_pythonfmu.so"


def compiler() -> str | None:
    """The C compiler used (``cc``, else ``gcc``), or None if there is none."""
    return shutil.which("cc") or shutil.which("gcc")


@functools.lru_cache(maxsize=None)
def compiler_id() -> str:
    """First line of the compiler's ``--version`` ("none" without a compiler)."""
    cc = compiler()
    if cc is None:
        return "none"
    out = subprocess.run([cc, "--version"], capture_output=True, text=True).stdout
    return (out.splitlines() or ["unknown"])[0]


def fmi_headers() -> Path:
    """Folder with the standard FMI 2.0 headers (shipped with fmpy)."""
    import fmpy

    return Path(fmpy.__file__).parent / "c-code"


def compile_library(source: Path) -> bytes:
    """The front end compiled from ``source`` (RuntimeError naming the problem)."""
    cc = compiler()
    if cc is None:
        raise RuntimeError(f"no C compiler (cc or gcc) to build {source.name}, the FMUs' "
                           "FMI status library; install one (e.g. apt-get install gcc)")
    with tempfile.TemporaryDirectory(prefix="wallmo_fmi_status_") as tmp:
        tmp = Path(tmp)
        (tmp / source.name).write_bytes(source.read_bytes())
        cmd = [cc, *CFLAGS, "-I", str(fmi_headers()), "-o", "front.so", source.name, *LIBS]
        proc = subprocess.run(cmd, cwd=tmp, capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(f"cannot compile {source}:\n{proc.stdout}{proc.stderr}")
        return (tmp / "front.so").read_bytes()


def wrap_binaries(entries: dict[str, bytes], model: str, library: bytes) -> dict[str, bytes]:
    """FMU entries with ``library`` as the Linux binary and pythonfmu's beside it."""
    key = f"binaries/linux64/{model}.so"
    if key not in entries:
        raise RuntimeError(f"{model}: pythonfmu built no {key}")
    out = dict(entries)
    out[f"binaries/linux64/{model}{INNER_SUFFIX}"] = out.pop(key)
    out[key] = library
    return out
