"""The FMUs' FMI status front end: a small C library in front of pythonfmu's (Linux, Windows).

pythonfmu 0.7.0's export library maps a slave's ``do_step`` returning False to
fmi2Discard and any Python exception to fmi2Fatal; it has no way to return
fmi2Error (PySlaveInstance::handle_py_exception throws pythonfmu::fatal_error,
which fmi2.cpp turns into fmi2Fatal; its fmi2Error branch only catches C++
exceptions the Python side cannot raise).  ``fmus/common/wallmo_fmi2_status.c``
forwards every FMI call to pythonfmu's library and returns fmi2Error from a call
during which the slave logged an error (see that file).  :func:`wrap_binaries`
puts it in an FMU as ``binaries/linux64/<model>.so`` with pythonfmu's library
renamed ``<model>_pythonfmu.so``, and, built for Windows, as
``binaries/win64/<model>.dll`` with pythonfmu's DLL renamed ``<model>_pythonfmu.dll``.

pythonfmu's library does not link libpython, so outside a Python process it
cannot load.  The front end first makes a CPython shared library's symbols
available (the host's interpreter, the one ``WALLMO_PYTHON_LIBRARY`` names, a
portable FMU's own in LINUX_RUNTIME, the one that built the FMU, then the standard
names; see the C file).  The build
records the building interpreter's shared library (:func:`build_python_library`)
in ``resources/wallmo_python_library.txt``.

The front end also enforces the FMI 2.0 co-simulation state machine and checks
every value reference against the FMU's variables: :func:`variables_header`
turns the FMU's modelDescription.xml (made from the slave's variable table)
into the C table the front end is compiled with, so each FMU's library knows
exactly the variables its master reads.

The build is deterministic on a given compiler: fixed flags, no debug
information, a relative source name; :func:`compiler_id` is part of the FMU's
input hash.  The compiler is the system's ``cc`` (or ``gcc``) where there is
one, else zig's clang from the ``ziglang`` package (a dependency on Linux),
targeting a fixed old glibc so that its output does not depend on the build
machine.  The FMI headers are fmpy's copies of the standard ones.

The Windows front end is the same C source cross-compiled by zig's clang for
x86_64-windows-gnu (:func:`windows_compiler`; zig links its own mingw-w64 runtime,
built into zig's cache by the first Windows compile, which takes minutes), in a build
that asks for it (``fmu_build.build_all(..., windows=True)``).  Elsewhere, and where
zig cannot be had (the build then says so in one line), binaries/win64 is pythonfmu's
DLL as it is (there a bad input gives fmi2OK, and fmi2Discard from the next step).
"""
from __future__ import annotations

import functools
import importlib.util
import re
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path
from xml.etree import ElementTree

#: Compiler flags of the front end (C99, optimised, no debug information, position
#: independent, only the fmi2* symbols exported).
CFLAGS = ("-std=c99", "-O2", "-g0", "-Wall", "-Wextra", "-fPIC", "-shared", "-fvisibility=hidden")
LIBS = ("-ldl", "-lpthread")
#: Suffix of pythonfmu's library next to the front end (INNER_SUFFIX in the C file).
INNER_SUFFIX = "_pythonfmu.so"
#: The same for the Windows DLL (INNER_SUFFIX_WIN64 in the C file).
INNER_SUFFIX_WIN64 = "_pythonfmu.dll"
#: Compiler flags of the Windows front end: as CFLAGS, stripped (-s: no PDB file, and zig's
#: output is then the same bytes on every build); a DLL exports only what it marks dllexport.
WINDOWS_CFLAGS = ("-std=c99", "-O2", "-g0", "-s", "-Wall", "-Wextra", "-shared")
#: zig's target for binaries/win64: x86-64 Windows with zig's mingw-w64 runtime (UCRT).
WINDOWS_TARGET = "x86_64-windows-gnu"
#: The folder, beside the Windows front end, of the CPython runtime a portable FMU bundles
#: (RUNTIME_FOLDER_WIN64 in the C file; see fmu_build.runtime_windows).
RUNTIME_FOLDER_WIN64 = "python"
#: Where an FMU records the build's Python shared library (RECORDED_PYTHON in the C file).
RECORDED_PYTHON = "resources/wallmo_python_library.txt"
#: Environment variable naming the CPython shared library an FMU uses (PYTHON_ENV in the C file).
PYTHON_ENV = "WALLMO_PYTHON_LIBRARY"
#: A portable FMU's bundled CPython runtime for Linux, relative to the FMU's root folder
#: (LINUX_RUNTIME in the C file; fmu_build.runtime_linux makes it).
LINUX_RUNTIME = "binaries/linux64/runtime"
#: The names above that the C file defines too (``#define NAME "value"``): compile_library
#: refuses a front end whose value differs (c_constant_problems).
SHARED_WITH_C = ("INNER_SUFFIX", "INNER_SUFFIX_WIN64", "RECORDED_PYTHON", "PYTHON_ENV", "RUNTIME_FOLDER_WIN64",
                 "LINUX_RUNTIME")
#: zig's target: x86-64 Linux with glibc 2.17 (zig links against its own stubs of that
#: version, so the binary neither depends on the build machine's glibc nor needs a newer one).
ZIG_TARGET = "x86_64-linux-gnu.2.17"
#: The generated table's file name (included by the C file).
VARIABLES_HEADER = "wallmo_fmi2_variables.h"
#: FMI 2.0 default of ``initial`` by causality (and variability) where the attribute is absent.
_DEFAULT_INITIAL = {"parameter": "exact", "calculatedParameter": "calculated", "output": "calculated",
                    "local": "calculated", "input": "", "independent": ""}
#: Capabilities the front end answers itself with fmi2Error: the FMU must not declare them.
_UNSUPPORTED = {"canInterpolateInputs": "false", "providesDirectionalDerivative": "false",
                "maxOutputDerivativeOrder": "0", "canRunAsynchronuously": "false"}
#: Capabilities the front end relies on (it wraps pythonfmu's FMU state functions).
_REQUIRED = {"canGetAndSetFMUstate": "true", "canSerializeFMUstate": "true"}
_PLAIN = re.compile(r"[A-Za-z0-9_.\[\], ]*")


def compiler() -> list[str] | None:
    """The C compiler command: the system's ``cc`` (else ``gcc``); else zig's ``cc`` from the
    ``ziglang`` package of this Python; None if there is neither."""
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc:
        return [cc]
    if importlib.util.find_spec("ziglang") is not None:
        return [sys.executable, "-m", "ziglang", "cc", "-target", ZIG_TARGET]
    return None


@functools.lru_cache(maxsize=None)
def compiler_id() -> str:
    """What identifies the compiler's output: the first line of its ``--version``, and for zig
    also zig's own version and target ("none" without a compiler)."""
    cc = compiler()
    if cc is None:
        return "none"
    out = subprocess.run([*cc, "--version"], capture_output=True, text=True).stdout
    first = (out.splitlines() or ["unknown"])[0]
    if cc[1:3] == ["-m", "ziglang"]:
        zig = subprocess.run([sys.executable, "-m", "ziglang", "version"], capture_output=True, text=True)
        return f"zig {zig.stdout.strip()} cc -target {ZIG_TARGET} ({first})"
    return first


def windows_compiler() -> list[str] | None:
    """The C compiler command for binaries/win64: zig's ``cc`` for WINDOWS_TARGET from the
    ``ziglang`` package of this Python; None if that package is not installed."""
    if importlib.util.find_spec("ziglang") is None:
        return None
    return [sys.executable, "-m", "ziglang", "cc", "-target", WINDOWS_TARGET]


@functools.lru_cache(maxsize=None)
def windows_compiler_id() -> str:
    """What identifies the Windows compiler's output: zig's version and target ("none" without
    zig)."""
    cc = windows_compiler()
    if cc is None:
        return "none"
    zig = subprocess.run([sys.executable, "-m", "ziglang", "version"], capture_output=True, text=True)
    return f"zig {zig.stdout.strip()} cc -target {WINDOWS_TARGET}"


def build_python_library() -> Path | None:
    """The shared library of the Python running this build (sysconfig's LIBDIR with
    INSTSONAME, else LDLIBRARY), None if it has none (a static build).  Recorded in each FMU
    as the first guess where to find a Python."""
    libdir = sysconfig.get_config_var("LIBDIR")
    if not libdir:
        return None
    for name in (sysconfig.get_config_var("INSTSONAME"), sysconfig.get_config_var("LDLIBRARY")):
        if name and ".so" in name and (Path(libdir) / name).is_file():
            return Path(libdir) / name
    return None


def fmi_headers() -> Path:
    """Folder with the standard FMI 2.0 headers (shipped with fmpy)."""
    import fmpy

    return Path(fmpy.__file__).parent / "c-code"


def _c_string(text: str, what: str) -> str:
    if not _PLAIN.fullmatch(text):
        raise ValueError(f"{what} {text!r}: only letters, digits and _.[], may go into the FMI front end")
    return f'"{text}"'


def variables_header(model_description: bytes) -> bytes:
    """The C table (MODEL_NAME, VARIABLES[] sorted by value reference) of the FMU whose
    modelDescription.xml is ``model_description``.

    Raises ValueError if the description declares a capability the front end does not
    forward (it answers those calls with fmi2Error), lacks one it needs, or repeats a value
    reference within a type.
    """
    root = ElementTree.fromstring(model_description)
    cs = root.find("CoSimulation")
    if cs is None:
        raise ValueError("the FMU has no CoSimulation element")
    for flag, want in {**_UNSUPPORTED, **_REQUIRED}.items():
        default = "0" if flag == "maxOutputDerivativeOrder" else "false"
        if cs.get(flag, default) != want:
            raise ValueError(f"the FMI front end needs {flag}=\"{want}\", the FMU declares {cs.get(flag)!r}")
    rows = []
    for sv in root.iter("ScalarVariable"):
        kind = sv[0].tag
        if kind not in ("Real", "Integer", "Boolean", "String"):
            raise ValueError(f"{sv.get('name')}: type {kind} is not an FMI 2.0 scalar type")
        causality = sv.get("causality", "local")
        variability = sv.get("variability", "continuous" if kind == "Real" else "discrete")
        initial = sv.get("initial", _DEFAULT_INITIAL.get(causality, ""))
        rows.append((int(sv.get("valueReference")), kind, sv.get("name"), causality, variability, initial))
    rows.sort()
    if len({(vr, kind) for vr, kind, *_ in rows}) != len(rows) or len({vr for vr, *_ in rows}) != len(rows):
        raise ValueError("the FMI front end needs one variable per value reference")
    model = _c_string(root.get("modelName", ""), "model name")
    lines = [f"/* {root.get('modelName')}'s variables, from its modelDescription.xml (generated by the build). */",
             f"#define MODEL_NAME {model}",
             "static const Variable VARIABLES[] = {"]
    for vr, kind, name, causality, variability, initial in rows:
        fields = ", ".join(_c_string(x, "variable field") for x in (name, causality, variability, initial))
        lines.append(f"    {{{vr}u, Type{kind}, {fields}}},")
    lines.append("};")
    return ("\n".join(lines) + "\n").encode("ascii")


def compile_c(source: Path, output: Path, flags: tuple[str, ...] = CFLAGS, libs: tuple[str, ...] = LIBS,
              headers: dict[str, bytes] | None = None, cc: list[str] | None = None) -> Path:
    """Compile ``source`` to ``output`` with ``cc`` (default :func:`compiler`; the FMI headers on
    the include path, and ``headers``, file name -> content, beside the source), in a scratch
    folder under a relative name so the result does not depend on where the source lives;
    RuntimeError naming the problem.  For Windows (a ``cc`` with WINDOWS_TARGET) the scratch
    output has ``output``'s name, which the linker writes into the DLL's export table."""
    windows = cc is not None and WINDOWS_TARGET in cc
    cc = cc or compiler()
    if cc is None:
        raise RuntimeError(f"no C compiler to build {source.name}: there is no cc or gcc on PATH "
                           "and the ziglang package (a dependency of wallmo on Linux) is not installed; "
                           "install one (e.g. apt-get install gcc, or pip install ziglang)")
    with tempfile.TemporaryDirectory(prefix="wallmo_cc_") as tmp:
        tmp = Path(tmp)
        (tmp / source.name).write_bytes(source.read_bytes())
        for name, data in (headers or {}).items():
            (tmp / name).write_bytes(data)
        out = output.name if windows else "out.bin"
        cmd = [*cc, *flags, "-I", str(fmi_headers()), "-o", out, source.name, *libs]
        proc = subprocess.run(cmd, cwd=tmp, capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(f"cannot compile {source} with {' '.join(cc)}:\n{proc.stdout}{proc.stderr}")
        output.write_bytes((tmp / out).read_bytes())
    output.chmod(0o755)
    return output


def c_constant_problems(c_source: str, where: str = "front end") -> list[str]:
    """One message per name of SHARED_WITH_C that ``c_source`` does not #define to this
    module's value."""
    problems = []
    for name in SHARED_WITH_C:
        found = re.findall(rf'^[ \t]*#define[ \t]+{name}[ \t]+"([^"\n]*)"', c_source, re.M)
        if found != [globals()[name]]:
            problems.append(f"{where}: #define {name} is {found or 'missing'}, but "
                            f"wallmo.system.fmu_build.fmi_status.{name} is {globals()[name]!r}")
    return problems


def compile_library(source: Path, model_description: bytes, platform: str = "linux64") -> bytes:
    """The front end compiled from ``source`` for the FMU whose modelDescription.xml is
    ``model_description``, for ``platform`` ("linux64" with :func:`compiler`, "win64" with
    :func:`windows_compiler`; RuntimeError naming the problem)."""
    problems = c_constant_problems(source.read_text(encoding="utf-8"), str(source))
    if problems:
        raise RuntimeError("the front end and the build disagree:\n  " + "\n  ".join(problems))
    headers = {VARIABLES_HEADER: variables_header(model_description)}
    with tempfile.TemporaryDirectory(prefix="wallmo_fmi_status_") as tmp:
        if platform == "linux64":
            return compile_c(source, Path(tmp) / "front.so", headers=headers).read_bytes()
        if platform != "win64":
            raise ValueError(f"no front end for platform {platform!r} (linux64, win64)")
        cc = windows_compiler()
        if cc is None:
            raise RuntimeError("no compiler for the Windows front end: the ziglang package is not installed")
        name = ElementTree.fromstring(model_description).find("CoSimulation").get("modelIdentifier")
        return compile_c(source, Path(tmp) / f"{name}.dll", flags=WINDOWS_CFLAGS, libs=(), headers=headers,
                         cc=cc).read_bytes()


def wrap_binaries(entries: dict[str, bytes], model: str, library: bytes,
                  python_library: Path | None = None, windows_library: bytes | None = None) -> dict[str, bytes]:
    """FMU entries with ``library`` as the Linux binary and pythonfmu's beside it, and the
    path of ``python_library`` (the build's Python, if any) recorded in RECORDED_PYTHON; with
    ``windows_library`` also that as the Windows binary and pythonfmu's DLL beside it (without,
    pythonfmu's DLL stays the Windows binary)."""
    out = dict(entries)
    wrapped = [(f"binaries/linux64/{model}.so", INNER_SUFFIX, library)]
    if windows_library is not None:
        wrapped.append((f"binaries/win64/{model}.dll", INNER_SUFFIX_WIN64, windows_library))
    for key, suffix, front in wrapped:
        if key not in entries:
            raise RuntimeError(f"{model}: pythonfmu built no {key}")
        out[key.rsplit(".", 1)[0] + suffix] = out.pop(key)
        out[key] = front
    if python_library is not None:
        out[RECORDED_PYTHON] = f"{python_library}\n".encode()
    return out


def no_windows_compiler_line() -> str:
    """The build's one line when it cannot make the Windows front end."""
    return ("wallmo build: no zig (the ziglang package) to compile the Windows FMI front end: "
            "binaries/win64 keeps pythonfmu's own DLL (no fmi2Error semantics, no state machine); "
            "pip install ziglang to build it")
