"""The standard-library modules a portable FMU's bundle imports, for every platform's runtime.

The one way both runtimes (:mod:`.runtime_linux`, :mod:`.runtime_windows`) cut their CPython's
standard library: each gives :func:`bundle_modules` its own library (the build's on Linux, the
embeddable package's zip on Windows) and packages what comes back.  It is read from the
sources, not measured by importing, because a Windows cut is computed on Linux, where the
Windows branches (``nt``, ``_winapi``, ``msvcrt``, ``_overlapped``) never run.

Starting from the bundle's own sources (:func:`bundle_roots`), every import statement (at any
depth: in functions, on every platform's branch) is followed into the library's modules and
from there on, as far as the library has them.  Only the imports in an
``if __name__ == "__main__":`` block, and in private top-level functions that only that block
calls (directly or through each other), are not followed: no import of the module runs them
(heapq's and pickle's doctest there would pull in unittest, asyncio and pydoc; random's
``_test_generator`` statistics and decimal).  Every other import counts, called or not, which
over-approximates a run (bytes, never a missing module).  Optional imports (in a ``try`` that
catches ImportError) count too: the library runs without them, but maybe badly (uuid without
``_uuid`` runs ``ipconfig /all`` on Windows, ``ip link`` on Linux, in the host's process, for
the first uuid1() of each process: pythonfmu's first instantiation).  LEFT_OUT is the one list of modules left out on
purpose, each with its reason.  Imports by a computed name are invisible here: what CPython
itself imports that way (the codecs of ``encodings``) is taken whole (WHOLE_PACKAGES).
"""
from __future__ import annotations

import ast
import functools
from pathlib import Path
from typing import Callable, Iterable, Iterator, NamedTuple

from .bundle import CORE_DIR, core_files, module_name
from .sources import SLAVES, SUPPORT


class Module(NamedTuple):
    """One module: its source (None for an extension module or one without source) and
    whether it is a package."""
    source: bytes | None
    package: bool


#: Modules the bundle's imports reach that no FMU runs, left out on every platform: module -> why.
#: A module left out is not followed either (what only it imports is left out with it).
LEFT_OUT: dict[str, str] = {
    "_ssl": "OpenSSL (6 MB on Windows, libssl on Linux); ssl is reached only through urllib",
    "_hashlib": "OpenSSL again; hashlib falls back to CPython's built-in hashes without it",
    "_bz2": "zipfile, tarfile and shutil import it guarded; an FMU opens no bz2 archive "
            "(on Linux it needs libbz2)",
    "_lzma": "as _bz2, for xz archives (on Linux it needs liblzma)",
    "urllib.request": "only xml.dom.xmlbuilder's functions that fetch an external entity by URL "
                      "import it (and xml.sax.saxutils, which nothing loads when the bundle "
                      "imports); it would bring http, email, socket and ssl",
    "importlib.metadata": "only PathFinder.find_distributions imports it, to list installed "
                          "distributions, which an FMU never asks for; it would bring email",
    "unicodedata": "only the idna codec (encodings.idna, through stringprep) imports it, for "
                   "internationalised host names, which no FMU encodes; 0.4 MB in the FMU per platform",
}
#: Packages CPython imports by computed names, kept whole: the codec of the host's locale
#: (or the user's ANSI code page on Windows) is looked up by name at start-up.
WHOLE_PACKAGES = ("encodings",)

#: What the caller's library has: a module's dotted name -> Module, None if it has no such module.
Finder = Callable[[str], "Module | None"]


def _is_main_block(node: ast.AST) -> bool:
    test = node.test if isinstance(node, ast.If) else None
    return (isinstance(test, ast.Compare) and isinstance(test.left, ast.Name) and test.left.id == "__name__"
            and len(test.comparators) == 1 and isinstance(test.comparators[0], ast.Constant)
            and test.comparators[0].value == "__main__")


def _reached(start: set[str], bodies: dict[str, set[str]]) -> set[str]:
    """``start`` and the names that the bodies (function name -> names it uses) of the
    functions among them use, transitively."""
    reached, todo = set(start), list(start)
    while todo:
        for name in bodies.get(todo.pop(), ()):
            if name not in reached:
                reached.add(name)
                todo.append(name)
    return reached


def _main_only_functions(tree: ast.Module) -> set[str]:
    """Private top-level functions that only the module's ``__main__`` block calls, directly or
    through each other (random's ``_test`` and the ``_test_generator`` that only it calls)."""
    def used(node: ast.AST) -> set[str]:
        return {n.id for n in ast.walk(node) if isinstance(n, ast.Name)}

    private = {node.name: used(node) for node in tree.body
               if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.name.startswith("_")}
    on_import = set().union(*(used(node) for node in tree.body
                              if not _is_main_block(node) and getattr(node, "name", None) not in private))
    in_main = set().union(*(used(node) for node in tree.body if _is_main_block(node)))
    return (_reached(in_main, private) - _reached(on_import, private)) & set(private)


def imports_of(source: bytes, where: str = "<module>") -> Iterator[tuple[int, str, tuple[str, ...]]]:
    """(level, name, fromlist) of every import in ``source`` that is followed (level 0:
    absolute), but for those that only the ``__main__`` block runs."""
    tree = ast.parse(source, filename=where)
    skipped = _main_only_functions(tree)

    def walk(node: ast.AST) -> Iterator[tuple[int, str, tuple[str, ...]]]:
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield 0, alias.name, ()
        elif isinstance(node, ast.ImportFrom):
            yield node.level, node.module or "", tuple(a.name for a in node.names)
        children = node.orelse if _is_main_block(node) else ast.iter_child_nodes(node)
        for child in children:
            yield from walk(child)

    for node in tree.body:
        if not (isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.name in skipped):
            yield from walk(node)


@functools.lru_cache(maxsize=None)
def _followed_imports(source: bytes, where: str) -> tuple[tuple[int, str, tuple[str, ...]], ...]:
    """imports_of, parsed once per process: the two platforms' libraries share most sources
    (the Windows cut reads this build's own), and parsing them is most of a cut's time."""
    return tuple(imports_of(source, where))


def _absolute(level: int, name: str, importer: str, is_package: bool) -> str | None:
    """The absolute name of ``name`` imported at ``level`` by module ``importer`` ("" for
    the top level itself, None if it reaches outside)."""
    if level == 0:
        return name
    parts = importer.split(".") if is_package else importer.split(".")[:-1]
    if level - 1 > len(parts):
        return None
    base = parts[:len(parts) - (level - 1)]
    return ".".join(base + ([name] if name else []))


def imported_modules(roots: Iterable[tuple[str, Module]], find: Finder) -> set[str]:
    """The dotted names of the library's modules (as ``find`` knows them) that the ``roots``
    (the bundle's modules: name and Module) import, directly or through each other: each with
    its parent packages, and a ``from package import name`` taking the submodule ``name``."""
    found: set[str] = set()
    todo = list(roots)

    def add(name: str) -> None:
        parts = name.split(".")
        for i in range(1, len(parts) + 1):
            dotted = ".".join(parts[:i])
            if dotted in found:
                continue
            module = find(dotted)
            if module is None:
                return
            found.add(dotted)
            todo.append((dotted, module))

    while todo:
        importer, module = todo.pop()
        if module.source is None:
            continue
        for level, name, fromlist in _followed_imports(module.source, importer):
            target = _absolute(level, name, importer, module.package)
            if target is None:
                continue
            if target:
                add(target)
            for item in fromlist:
                if item != "*":
                    add(f"{target}.{item}" if target else item)
    return found


def bundle_roots() -> list[tuple[str, Module]]:
    """The bundle's own modules, as the FMUs carry them: the slaves, their shared helpers, the
    bundled core, and pythonfmu's package (its top-level modules, not its tests)."""
    import pythonfmu        # here, not at the top: only a portable build needs it

    roots = [(path.stem, Module(path.read_bytes(), False)) for path in (*SLAVES.values(), SUPPORT)]
    for rel, data in core_files(None):         # what any FMU bundles: the runtime is shared
        roots.append((".".join(filter(None, [CORE_DIR, module_name(rel)])), Module(data, rel.endswith("__init__.py"))))
    for path in sorted(Path(pythonfmu.__file__).parent.glob("*.py")):
        name = "pythonfmu" if path.stem == "__init__" else f"pythonfmu.{path.stem}"
        roots.append((name, Module(path.read_bytes(), path.stem == "__init__")))
    return roots


def bundle_modules(library: dict[str, Module]) -> set[str]:
    """The names of the modules of ``library`` (a CPython's standard library: dotted name ->
    Module, extension modules with no source) that the bundle needs: what
    :func:`bundle_roots` import, as :func:`imported_modules` follows it, with WHOLE_PACKAGES
    and without LEFT_OUT."""
    whole = [(name, module) for name, module in library.items() if name.split(".")[0] in WHOLE_PACKAGES]
    roots = bundle_roots() + whole
    found = imported_modules(roots, lambda name: None if name in LEFT_OUT else library.get(name))
    return found | {name for name, _ in whole}
