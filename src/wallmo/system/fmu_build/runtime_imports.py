"""The part of the build Python's standard library a bundled runtime needs, measured from imports.

In a fresh ``python -I -S`` of the build's Python (no site: the bundled runtime starts the
same way) the FMUs' staged Python code is put on the path (the three slave scripts, the shared
helpers under their private name, every bundled core module, pythonfmu's package as each FMU
carries it) and imported, and so is every module that code names in an import statement
anywhere (inside functions too: the imports a lifecycle makes late).  What the process then has loaded is the cut: the modules CPython imports to start,
those the FMUs import, and what those import when they load, plus the whole ``encodings``
package (the host's locale picks the codec at start-up).  Only files of the standard library
count (the FMUs' own code is in their resources/).  An extension module (lib-dynload) is kept
if it needs no library besides glibc's and ALLOWED_LIBRARIES (``optional`` lists those left
out and why; every import of them in the standard library is guarded, e.g. uuid's
``import _uuid``).  The native tests run a full lifecycle on the result.
"""
from __future__ import annotations

import ast
import functools
import json
import subprocess
import sys
import sysconfig
import tempfile
from dataclasses import dataclass
from pathlib import Path

from .bundle import CORE_DIR, core_files, stage_slave_source, support_module_name
from .sources import CORE_SRC, SLAVES, SUPPORT

#: Packages taken whole: the codec CPython needs at start-up depends on the host's locale.
WHOLE_PACKAGES = ("encodings",)
#: Libraries every glibc system has (an extension module needing only these is bundled).
GLIBC_LIBRARIES = frozenset({"libc.so.6", "libm.so.6", "libpthread.so.0", "libdl.so.2", "librt.so.1",
                             "libutil.so.1", "ld-linux-x86-64.so.2"})
#: Other libraries the runtime carries for the extension modules that need them: zlib is small,
#: and binascii links it (zipfile, which pythonfmu's package imports, imports binascii).
ALLOWED_LIBRARIES = frozenset({"libz.so.1"})


@dataclass(frozen=True)
class StdlibCut:
    """Pure modules (dotted name -> source file) and extension modules (name -> file) to
    bundle, and the extension modules found but left out (name -> the libraries they need)."""

    modules: dict[str, Path]
    extensions: dict[str, Path]
    optional: dict[str, tuple[str, ...]]


def stdlib_dir() -> Path:
    """The build Python's standard library folder (its base installation's, in a venv)."""
    return Path(sysconfig.get_path("stdlib"))


def _stage(folder: Path) -> list[str]:
    """The FMUs' Python code written into ``folder`` as their resources/ hold it; returns the
    top-level module names it defines."""
    support_data = SUPPORT.read_bytes()
    private = support_module_name(support_data)
    (folder / f"{private}.py").write_bytes(support_data)
    names = [private]
    for path in SLAVES.values():
        staged = stage_slave_source(path.read_text(encoding="utf-8"), private, str(path))
        (folder / path.name).write_text(staged, encoding="utf-8")
        names.append(path.stem)
    for rel, data in core_files(CORE_SRC):
        (folder / CORE_DIR / rel).parent.mkdir(parents=True, exist_ok=True)
        (folder / CORE_DIR / rel).write_bytes(data)
        if rel != "__init__.py":
            names.append(f"{CORE_DIR}.{rel[:-len('.py')].replace('/', '.').removesuffix('.__init__')}")
    # pythonfmu's package as each FMU carries it: its top-level modules (not its tests)
    (folder / "pythonfmu").mkdir()
    for file in sorted(Path(__import__("pythonfmu").__file__).resolve().parent.glob("*.py")):
        (folder / "pythonfmu" / file.name).write_bytes(file.read_bytes())
    return names + ["pythonfmu", "pythonfmu.fmi2slave"]


def named_imports(folder: Path) -> set[str]:
    """Every module an import statement in the Python files under ``folder`` names (absolute
    imports only; for ``from X import Y`` both X and X.Y, since Y may be a submodule)."""
    names = set()
    for file in sorted(folder.rglob("*.py")):
        for node in ast.walk(ast.parse(file.read_bytes(), filename=str(file))):
            if isinstance(node, ast.Import):
                names.update(alias.name for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module)
                names.update(f"{node.module}.{alias.name}" for alias in node.names if alias.name != "*")
    return names


#: Run in the measuring process: import each name of argv[2:] with argv[1] (JSON list) first on
#: sys.path; print {module: file} of every module then loaded.
_MEASURE = """
import importlib, json, sys
sys.path[:0] = json.loads(sys.argv[1])
for name in sys.argv[2:]:
    try:
        importlib.import_module(name)
    except ImportError:      # a name that is no module (from X import function)
        pass
print(json.dumps({k: getattr(m, "__file__", None) for k, m in sorted(sys.modules.items())}))
"""


def loaded_modules(path: list[Path], names: list[str]) -> dict[str, str | None]:
    """{module: file or None} loaded by a fresh ``python -I -S`` of the build's Python that
    imports ``names`` with ``path`` first on its sys.path."""
    out = subprocess.run([sys.executable, "-I", "-S", "-c", _MEASURE, json.dumps([str(p) for p in path]),
                          *names, *WHOLE_PACKAGES], capture_output=True, text=True, check=True,
                         env={"PATH": "/usr/bin:/bin"}).stdout
    return json.loads(out)


def needed_libraries(elf: Path) -> tuple[str, ...]:
    """The DT_NEEDED names of the ELF shared object ``elf`` (64-bit little-endian)."""
    data = elf.read_bytes()
    shoff = int.from_bytes(data[0x28:0x30], "little")
    shentsize, shnum = int.from_bytes(data[0x3A:0x3C], "little"), int.from_bytes(data[0x3C:0x3E], "little")
    sections = [data[shoff + i * shentsize: shoff + (i + 1) * shentsize] for i in range(shnum)]

    def field(sh: bytes, at: int) -> int:
        return int.from_bytes(sh[at:at + 8], "little")

    dynamic = next((sh for sh in sections if int.from_bytes(sh[4:8], "little") == 6), None)  # SHT_DYNAMIC
    if dynamic is None:
        return ()
    strtab = sections[int.from_bytes(dynamic[40:44], "little")]                            # sh_link
    strings = data[field(strtab, 24): field(strtab, 24) + field(strtab, 32)]
    entries = data[field(dynamic, 24): field(dynamic, 24) + field(dynamic, 32)]
    needed = []
    for i in range(0, len(entries), 16):
        tag, value = int.from_bytes(entries[i:i + 8], "little"), int.from_bytes(entries[i + 8:i + 16], "little")
        if tag == 1:                                                                        # DT_NEEDED
            needed.append(strings[value:strings.index(b"\0", value)].decode())
    return tuple(needed)


@functools.lru_cache(maxsize=None)
def stdlib_cut() -> StdlibCut:
    """What of the standard library the bundled runtime carries (see the module's docstring)."""
    stdlib = stdlib_dir()
    with tempfile.TemporaryDirectory(prefix="wallmo_runtime_") as tmp:
        stage = Path(tmp)
        names = _stage(stage)
        loaded = loaded_modules([stage], sorted(set(names) | named_imports(stage)))
    files = {name: Path(file).resolve() for name, file in loaded.items() if file}
    for package in WHOLE_PACKAGES:
        for file in sorted((stdlib / package).rglob("*.py")):
            rel = file.relative_to(stdlib).with_suffix("")
            files[".".join(rel.parts[:-1] if rel.name == "__init__" else rel.parts)] = file
    modules, extensions, optional = {}, {}, {}
    for name, file in files.items():
        if not file.is_relative_to(stdlib) or "site-packages" in file.parts:
            continue
        if file.suffix == ".py":
            modules[name] = file
        elif file.suffix == ".so":
            missing = tuple(n for n in needed_libraries(file) if n not in GLIBC_LIBRARIES | ALLOWED_LIBRARIES)
            (optional if missing else extensions)[name] = missing or file
    return StdlibCut(dict(sorted(modules.items())), dict(sorted(extensions.items())),
                     dict(sorted(optional.items())))
