"""The CPython runtime bundled in a portable FMU's binaries/linux64 (RUNTIME_DIR):

* ``libpython3.N.so.1.0``: the build's CPython shared library, stripped of its debugging
  symbols, with the folders of its configure prefix (the build machine's install folder, kept
  as strings; and in the extension modules, the folder CPython was compiled in) overwritten by
  a neutral path of the same length: the front end always sets the runtime's
  home and module path itself, so the prefix is never used;
* ``python3N.zip``: the standard library cut to what the FMUs import (:mod:`.runtime_linux_stdlib`),
  as bytecode (.pyc, hash-based and unchecked: deterministic bytes, no source needed);
* ``lib-dynload/``: the extension modules of that cut;
* ``deps/``: the libraries besides glibc that these and pythonfmu's library need (libstdc++,
  libgcc_s, zlib, libuuid), which the front end loads only where the system has none of that name.

The front end (fmus/common/wallmo_fmi2_status.c) finds it from its own path.  CPython's
licence goes into the FMU as LICENSE_ENTRY, and the system package's copyright file of each
library of deps/ beside it, where the build machine has one (Debian's).  A build Python without a shared library gives no
runtime: the build says so in one line and the FMU is a tool coupling (it needs a Python on
the target).
"""
from __future__ import annotations

import functools
import hashlib
import io
import py_compile
import re
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

from . import fmi_status
from .runtime_linux_stdlib import GLIBC_LIBRARIES, stdlib_cut, stdlib_dir

#: The runtime's folder in the FMU (the front end's LINUX_RUNTIME).
RUNTIME_DIR = fmi_status.LINUX_RUNTIME
#: Where the licences of what the runtime carries go in the FMU.
LICENSE_FOLDER = "documentation/licenses"
#: CPython's licence (the PSF licence agreement and its history) in the FMU.
LICENSE_ENTRY = f"{LICENSE_FOLDER}/CPython-linux64-LICENSE.txt"
#: What the configure prefix becomes in the bundled libpython (cut or padded to its length).
NEUTRAL_PREFIX = "/nonexistent/wallmo-runtime"
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)


@functools.lru_cache(maxsize=None)
def _say_once(line: str) -> None:
    print(line, file=sys.stderr)


def zip_name() -> str:
    """The standard library archive's name, as CPython names it (python311.zip)."""
    return f"python{sys.version_info.major}{sys.version_info.minor}.zip"


def strip_command() -> list[str] | None:
    """binutils' strip (only unneeded symbols: the dynamic symbol table stays), None without it."""
    strip = shutil.which("strip")
    return [strip, "--strip-unneeded"] if strip else None


def stripped(path: Path) -> bytes:
    """The bytes of the shared library ``path`` without its debugging and local symbols (as
    they are without strip)."""
    cmd = strip_command()
    if cmd is None:
        return path.read_bytes()
    with tempfile.TemporaryDirectory(prefix="wallmo_strip_") as tmp:
        out = Path(tmp) / path.name
        subprocess.run([*cmd, "-o", str(out), str(path)], check=True, capture_output=True)
        return out.read_bytes()


def neutral_path(length: int) -> bytes:
    """A path of ``length`` bytes that names nothing on any machine."""
    return (NEUTRAL_PREFIX + "_" * length)[:length].encode()


def build_paths() -> list[str]:
    """The build Python's installation folders and the folder it was compiled in, longest first
    (libpython records its prefix; an extension module may keep a source file's name)."""
    import sysconfig

    found = {sys.base_prefix, sys.base_exec_prefix, *(sysconfig.get_config_var(name) or "" for name in
                                                      ("prefix", "exec_prefix", "abs_srcdir", "abs_builddir"))}
    return sorted((p for p in found if len(p) > 1), key=len, reverse=True)


def without_prefixes(data: bytes) -> bytes:
    """``data`` with the folder part of every build path (all but its last component)
    overwritten by a neutral path of the same length.  The last component stays: the linker
    merges a string that ends another one into its tail, and libpython's version ("3.11.7") is
    the tail of its prefix (/root/.pyenv/versions/3.11.7)."""
    for path in build_paths():
        folder = path[:path.rstrip("/").rfind("/") + 1].encode()
        if len(folder) > 1:
            data = data.replace(path.encode(), neutral_path(len(folder) - 1) + path.encode()[len(folder) - 1:])
    return data


def dependencies(binaries: list[Path]) -> dict[str, Path]:
    """soname -> file of every library besides glibc's that ``binaries`` need, directly or
    through each other, as this machine's dynamic loader resolves them (``ldd``)."""
    found: dict[str, Path] = {}
    for binary in binaries:
        out = subprocess.run(["ldd", str(binary)], capture_output=True, text=True, check=True).stdout
        for name, path in re.findall(r"^\s*(\S+) => (/\S+)", out, re.M):
            if name not in GLIBC_LIBRARIES:
                found[name] = Path(path).resolve()
    return dict(sorted(found.items()))


def copyright_text(library: Path) -> bytes | None:
    """The copyright and licence file of the system package that installed ``library``
    (Debian's /usr/share/doc/<package>/copyright, found with ``dpkg -S``), None where there is
    no such package manager or file."""
    if shutil.which("dpkg") is None:
        return None
    text = str(library)
    for candidate in dict.fromkeys([text, text.replace("/usr/lib/", "/lib/", 1)]):   # merged /usr
        p = subprocess.run(["dpkg", "-S", candidate], capture_output=True, text=True)
        if p.returncode == 0 and p.stdout:
            package = p.stdout.split(":", 1)[0].strip()
            doc = Path("/usr/share/doc") / package / "copyright"
            if doc.is_file():
                return doc.read_bytes()
    return None


def pythonfmu_library() -> Path:
    """pythonfmu's Linux export library (each FMU's <model>_pythonfmu.so is a copy)."""
    import pythonfmu

    return Path(pythonfmu.__file__).parent / "resources" / "binaries" / "linux64" / "libpythonfmu-export.so"


def bytecode(source: Path, name: str) -> bytes:
    """``source`` compiled to a hash-based, unchecked .pyc whose code names ``name``."""
    with tempfile.TemporaryDirectory(prefix="wallmo_pyc_") as tmp:
        out = Path(tmp) / "module.pyc"
        py_compile.compile(str(source), cfile=str(out), dfile=name, doraise=True,
                           invalidation_mode=py_compile.PycInvalidationMode.UNCHECKED_HASH)
        return out.read_bytes()


def stdlib_zip() -> bytes:
    """The cut standard library as a zip of .pyc files, stored (zipimport then needs no zlib;
    the FMU's own zip compresses it), sorted, with fixed timestamps."""
    stdlib = stdlib_dir()
    files = sorted({file.relative_to(stdlib).as_posix(): file for file in stdlib_cut().modules.values()}.items())
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_STORED) as z:
        for rel, file in files:
            info = zipfile.ZipInfo(rel[:-len(".py")] + ".pyc", date_time=_ZIP_DATE)
            info.external_attr = 0o644 << 16
            z.writestr(info, bytecode(file, rel))
    return buf.getvalue()


def _entries_for(library: Path) -> dict[str, bytes]:
    cut = stdlib_cut()
    out = {f"{RUNTIME_DIR}/{library.name}": without_prefixes(stripped(library)),
           f"{RUNTIME_DIR}/{zip_name()}": stdlib_zip(),
           LICENSE_ENTRY: (stdlib_dir() / "LICENSE.txt").read_bytes()}
    for file in cut.extensions.values():
        out[f"{RUNTIME_DIR}/lib-dynload/{file.name}"] = without_prefixes(stripped(file))
    for soname, file in dependencies([library, pythonfmu_library(), *cut.extensions.values()]).items():
        out[f"{RUNTIME_DIR}/deps/{soname}"] = stripped(file)
        text = copyright_text(file)
        if text is not None:
            out[f"{LICENSE_FOLDER}/linux64-{soname}-copyright.txt"] = text
    return out


@functools.lru_cache(maxsize=None)
def entries() -> dict[str, bytes]:
    """FMU entries (zip name -> bytes) of the bundled runtime; none (said once) if the build's
    Python has no shared library."""
    library = fmi_status.build_python_library()
    if library is None:
        _say_once("wallmo build: this Python has no shared library (built without --enable-shared): "
                  "the portable FMUs carry no Linux runtime and need a CPython 3.10+ on the target")
        return {}
    return _entries_for(library)


@functools.lru_cache(maxsize=None)
def identity() -> str:
    """What identifies the bundled runtime (part of the FMU's input hash): the Python's version,
    strip's version, and a hash of the files it is made from (libpython, pythonfmu's library,
    the cut's modules and extension modules, the libraries of deps/)."""
    library = fmi_status.build_python_library()
    if library is None:
        return "none"
    cmd = strip_command()
    strip = subprocess.run([cmd[0], "--version"], capture_output=True, text=True).stdout.splitlines()[0] \
        if cmd else "no strip"
    cut = stdlib_cut()
    binaries = [library, pythonfmu_library(), *cut.extensions.values()]
    files = [*binaries, *cut.modules.values(), *dependencies(binaries).values()]
    h = hashlib.sha256()
    for file in files:
        h.update(f"{file.name}\0".encode())     # names only: the hash is the same on another machine
        h.update(hashlib.sha256(file.read_bytes()).digest())
    return f"CPython {sys.version.split()[0]} {library.name} {h.hexdigest()[:32]}; {strip}"
