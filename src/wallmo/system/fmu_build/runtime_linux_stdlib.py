"""The build Python's standard library as :mod:`.stdlib_cut` reads it, and the part of it the
Linux runtime carries.

The library is the build Python's own (its base installation's, in a venv): the .py files
under its stdlib folder (not site-packages) and the extension modules of its lib-dynload;
its built-in modules (``sys.builtin_module_names``: posix, _io, ...) are in libpython
itself, and CPython's frozen modules (zipimport, importlib._bootstrap) in its binary, so
neither is a file to carry.  :func:`stdlib_cut` is what :func:`.stdlib_cut.bundle_modules`
keeps of it.  An extension module of the cut must need no library besides glibc's and
ALLOWED_LIBRARIES (the runtime carries those in deps/): one that needs another is a
RuntimeError, to be left out in ``stdlib_cut.LEFT_OUT`` with its reason or allowed here.
"""
from __future__ import annotations

import functools
import importlib.machinery
import sysconfig
from dataclasses import dataclass
from pathlib import Path

from .stdlib_cut import Module, bundle_modules

#: Libraries every glibc system has (an extension module needing only these is bundled).
GLIBC_LIBRARIES = frozenset({"libc.so.6", "libm.so.6", "libpthread.so.0", "libdl.so.2", "librt.so.1",
                             "libutil.so.1", "ld-linux-x86-64.so.2"})
#: Other libraries the runtime carries for the extension modules that need them, both small:
#: zlib (binascii links it, and zipfile, which pythonfmu imports, imports binascii) and
#: libuuid (_uuid links it; without _uuid, uuid1() runs ``ip link`` in the host's process).
ALLOWED_LIBRARIES = frozenset({"libz.so.1", "libuuid.so.1"})


@dataclass(frozen=True)
class StdlibCut:
    """Pure modules (dotted name -> source file) and extension modules (name -> file) to bundle."""

    modules: dict[str, Path]
    extensions: dict[str, Path]


def stdlib_dir() -> Path:
    """The build Python's standard library folder (its base installation's, in a venv)."""
    return Path(sysconfig.get_path("stdlib"))


def library_files(stdlib: Path) -> dict[str, Path]:
    """Dotted module name -> file of every module of the standard library in ``stdlib``: its
    .py files (a package by its __init__.py) and lib-dynload's extension modules."""
    files = {}
    for file in sorted(stdlib.rglob("*.py")):
        rel = file.relative_to(stdlib).with_suffix("")
        if "site-packages" not in rel.parts:
            files[".".join(rel.parts[:-1] if rel.name == "__init__" else rel.parts)] = file
    for suffix in importlib.machinery.EXTENSION_SUFFIXES:
        for file in sorted((stdlib / "lib-dynload").glob(f"*{suffix}")):
            files.setdefault(file.name[:-len(suffix)], file)
    return files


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
    """What of the build's standard library the Linux runtime carries (see the module's docstring)."""
    files = library_files(stdlib_dir())
    library = {name: Module(file.read_bytes() if file.suffix == ".py" else None, file.name == "__init__.py")
               for name, file in files.items()}
    modules, extensions = {}, {}
    for name in sorted(bundle_modules(library)):
        file = files[name]
        if file.suffix == ".py":
            modules[name] = file
            continue
        missing = [n for n in needed_libraries(file) if n not in GLIBC_LIBRARIES | ALLOWED_LIBRARIES]
        if missing:
            raise RuntimeError(f"the bundle imports {name} ({file.name}), which needs {', '.join(missing)}: "
                               f"leave it out (stdlib_cut.LEFT_OUT) or carry the library "
                               f"(runtime_linux_stdlib.ALLOWED_LIBRARIES)")
        extensions[name] = file
    return StdlibCut(modules, extensions)
