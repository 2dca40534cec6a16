"""What goes into an FMU's resources/: the bundled core, the shared helpers, the staged slave.

The FMUs' Python code may import only the standard library (and the slaves pythonfmu, which
pythonfmu bundles itself): :func:`import_problems` finds every other import, and the build
refuses to bundle such code.  Each FMU bundles the core modules its slave reaches (the
slave's and the shared helpers' CORE_MODULES and what these import: :mod:`.reach`), and only
those; :func:`core_files` reads them, :func:`bundle_summary` says which.  They are copied under a
package file of their own (BUNDLE_INIT) into ``resources/_wallmo_core``, with the list of its
files (MANIFEST); the shared helpers go beside the slave script under a private,
content-derived name (:func:`support_module_name`), and the slave's one import of them is
rewritten in the staged copy (:func:`stage_slave_source`).
"""
from __future__ import annotations

import ast
import hashlib
import re
import sys
from pathlib import Path
from typing import Iterable

from .reach import CORE_MODULES, imports_of, module_file, reached_core, resolve, root_problems
from .sources import CORE_SRC, SLAVES, SUPPORT, SUPPORT_MODULE

#: How the one line of a slave that imports SUPPORT starts (rewritten in the staged copy).
SUPPORT_IMPORT = f"from {SUPPORT_MODULE} import "
#: Any import statement of SUPPORT_MODULE (there must be just the one, SUPPORT_IMPORT).
_ANY_SUPPORT_IMPORT = re.compile(rf"^[ \t]*(?:from|import)[ \t]+{SUPPORT_MODULE}\b", re.M)
#: The folder of resources/ holding the bundled core; the shared helpers find it by their
#: own CORE_DIR, which support_problems holds equal to this.
CORE_DIR = "_wallmo_core"
#: The list of the bundled core's files in the bundle folder, one relative path a line.
MANIFEST = "MODULES"
#: The FMU's defaults in its resources (:mod:`.defaults`); the shared helpers read it by
#: their own DEFAULTS_FILE, which support_problems holds equal to this.
DEFAULTS_FILE = "wallmo_defaults.json"
#: The bundle's package file: the package's own __init__.py exports the host-side
#: simulation (numpy), which no FMU runs.
BUNDLE_INIT = (b'"""The WallMo core modules an FMU runs, bundled by build_fmus.py '
               b'(standard library only)."""\n')
#: Top-level modules the slave scripts and their shared helpers may import besides the
#: standard library (pythonfmu bundles itself in every FMU's resources/).
SLAVE_IMPORTS = frozenset({"pythonfmu", SUPPORT_MODULE})


def import_problems(source: bytes, where: str, bundled: Iterable[str] | None = None,
                    allowed: Iterable[str] = (), dynamic: bool = False,
                    package: tuple[str, ...] = (), unbundled: str = "") -> list[str]:
    """Why the Python ``source`` (from file ``where``) cannot run in an FMU: one
    "file:line: ..." message per import it makes, anywhere in the file (inside functions
    too), of a module outside the standard library (sys.stdlib_module_names) and the
    top-level names ``allowed``.

    ``bundled``: the dotted names, relative to the bundle, of the modules a relative
    import may name (None: no relative import allowed); ``package``: the subpackage of
    the bundle the file is in (() for a top-level module).  ``dynamic``: allow
    ``importlib.import_module`` / ``__import__`` with a computed name; else only a
    literal name, which is checked like an import.  ``unbundled``: what to add to the message
    about a relative import of a module that is not bundled.
    """
    stdlib = sys.stdlib_module_names | set(allowed)
    siblings = None if bundled is None else set(bundled)
    problems = []
    try:
        found = imports_of(source, where)
    except SyntaxError as e:
        return [f"{where}:{e.lineno}: cannot be parsed: {e.msg}"]
    for imp in found:
        if imp.level is None:
            if not dynamic:
                problems.append(f"{where}:{imp.line}: imports a module by a computed name, "
                                f"which the build cannot check")
        elif imp.level == 0:
            top = imp.module.split(".")[0]
            if top not in stdlib:
                hint = (" (a core module imports its siblings relatively: the bundle is not named wallmo)"
                        if top == CORE_SRC.name else "")
                problems.append(f"{where}:{imp.line}: imports {imp.module!r}, which is not in the standard "
                                f"library: an FMU's Python code may import only the standard library"
                                f"{' and ' + ', '.join(sorted(allowed)) if allowed else ''}{hint}")
        else:
            names = None if siblings is None else resolve(imp.level, imp.relative_names(), package)
            if names is None:
                problems.append(f"{where}:{imp.line}: {imp.text!r} reaches outside the bundled modules")
            problems += [f"{where}:{imp.line}: imports the core module {name!r}, which is not bundled{unbundled}"
                         for name in names or () if name not in siblings]
    return problems


def check_imports(files: Iterable[tuple[str, bytes]], **kwargs) -> None:
    """Raise ValueError listing every import_problems of the (name, source) ``files``."""
    refuse([msg for where, data in files for msg in import_problems(data, where, **kwargs)])


def refuse(problems: list[str]) -> None:
    """Raise ValueError listing ``problems`` (import_problems messages), if there are any."""
    if problems:
        raise ValueError("refusing to bundle code an FMU could not run:\n  " + "\n  ".join(problems))


def support_problems(source: bytes, where: str = "shared helpers") -> list[str]:
    """Why the shared helpers ``source`` would not find what the build bundles: their
    top-level ``CORE_DIR = "..."`` must be CORE_DIR, and ``DEFAULTS_FILE`` DEFAULTS_FILE."""
    tree = ast.parse(source, filename=where)
    problems = []
    for name, expected in (("CORE_DIR", CORE_DIR), ("DEFAULTS_FILE", DEFAULTS_FILE)):
        values = [node.value.value for node in tree.body
                  if isinstance(node, ast.Assign) and isinstance(node.value, ast.Constant)
                  and any(isinstance(t, ast.Name) and t.id == name for t in node.targets)]
        if values != [expected]:
            problems.append(f"{where}: {name} is {values or 'missing'}, but the build writes {expected!r}")
    return problems


def fmu_code(model: str | None = None) -> list[tuple[str, bytes]]:
    """(file, source) of the code that reaches the core in ``model``'s FMU: its slave script and
    the shared helpers (model None: every slave, for what any FMU bundles)."""
    slaves = SLAVES.values() if model is None else [SLAVES[model]]
    return [(str(path), path.read_bytes()) for path in (*slaves, SUPPORT)]


def bundle_why(code: Iterable[tuple[str, bytes]], core_src: Path = CORE_SRC) -> dict[str, str]:
    """The core modules the ``code`` (fmu_code) reaches: dotted name -> why it is bundled.

    Raises ValueError if the code uses the core otherwise than its CORE_MODULES declare
    (root_problems)."""
    roots: dict[str, str] = {}
    problems: list[str] = []
    for where, data in code:
        names, found = root_problems(data, where, core_src)
        problems += found
        for name in names:
            roots.setdefault(name, f"{Path(where).name} declares it in {CORE_MODULES}")
    refuse(problems)
    return reached_core(roots, core_src)


def core_files(model: str | None = None, core_src: Path = CORE_SRC) -> list[tuple[str, bytes]]:
    """(relative path, bytes) of ``model``'s bundled core, sorted: the core modules that its
    slave and the shared helpers (:func:`fmu_code`) reach in ``core_src``, under the package
    file BUNDLE_INIT (model None: what any FMU bundles).

    Raises ValueError if the code uses the core otherwise than it declares, or if a bundled
    module imports anything but the standard library and the other bundled modules (the
    message says why that module is bundled).
    """
    why = bundle_why(fmu_code(model), core_src)
    out = [("__init__.py", BUNDLE_INIT)]
    out += [(rel, (core_src / rel).read_bytes()) for rel in (module_file(name, core_src) for name in why)]
    modules = {module_name(rel) for rel, _ in out}
    problems, reasons = [], []
    for rel, data in out:
        where = str(core_src / rel) if rel != "__init__.py" else "wallmo.system.fmu_build.BUNDLE_INIT"
        # the bundle holds every module of the core its relative imports name: the rest is missing
        found = import_problems(data, where, bundled=modules, package=tuple(rel.split("/")[:-1]),
                                unbundled=f": {core_src} has no such module")
        problems += found
        if found and rel != "__init__.py":
            reasons.append(f"({rel} is bundled because {why[module_name(rel)]})")
    refuse(problems + reasons)
    return sorted(out)


def manifest(files: Iterable[tuple[str, bytes]]) -> bytes:
    """MANIFEST's content: the relative paths of the bundled core's ``files``, one a line."""
    return "".join(f"{rel}\n" for rel, _ in sorted(files)).encode()


def bundled_modules(model: str | None = None, core_src: Path = CORE_SRC) -> tuple[str, ...]:
    """The dotted names of the core modules ``model``'s FMU bundles, sorted."""
    return tuple(sorted(filter(None, (module_name(rel) for rel, _ in core_files(model, core_src)))))


def bundle_summary(core_src: Path = CORE_SRC) -> list[str]:
    """One line per FMU: the core modules it bundles (what the build says)."""
    return [f"{model}.fmu bundles the core modules {', '.join(bundled_modules(model, core_src))}"
            for model in SLAVES]


def module_name(rel: str) -> str:
    """The dotted module name, within the bundle, of its file ``rel`` ("" for the package
    file itself; "strategies" for strategies/__init__.py)."""
    parts = rel[:-len(".py")].split("/")
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def digest(chunks: Iterable[bytes]) -> str:
    h = hashlib.sha256()
    for c in chunks:
        h.update(len(c).to_bytes(8, "little"))
        h.update(c)
    return h.hexdigest()


def core_bundle_id(model: str | None = None, core_src: Path = CORE_SRC) -> str:
    """Short hash of ``model``'s bundled core files (part of its private module name)."""
    return digest(x for rel, data in core_files(model, core_src) for x in (rel.encode(), data))[:16]


def support_module_name(data: bytes | None = None) -> str:
    """Private module name of the shared helpers in an FMU: from their content (``data``,
    default SUPPORT's) only, so equal copies share it and another version never does."""
    data = SUPPORT.read_bytes() if data is None else data
    return f"_wallmo_fmu_support_{hashlib.sha256(data).hexdigest()[:16]}"


def stage_slave_source(text: str, private: str, where: str = "slave") -> str:
    """The slave script ``text`` with its one ``from wallmo_fmu_support import ...`` line
    importing module ``private`` instead; nothing else changes.

    Raises ValueError unless exactly one line starts with SUPPORT_IMPORT and the script
    has no other import of ``wallmo_fmu_support`` (it would fail, or find the wrong copy,
    in the FMU).
    """
    lines = text.splitlines(keepends=True)
    hits = [i for i, line in enumerate(lines) if line.startswith(SUPPORT_IMPORT)]
    imports = len(_ANY_SUPPORT_IMPORT.findall(text))
    if len(hits) != 1 or imports != 1:
        raise ValueError(f"{where}: cannot bundle the shared helpers: need exactly one line starting "
                         f"{SUPPORT_IMPORT!r} and no other import of {SUPPORT_MODULE}, found {len(hits)} "
                         f"such line(s) and {imports} import(s) of it")
    i, = hits
    lines[i] = f"from {private} import " + lines[i][len(SUPPORT_IMPORT):]
    return "".join(lines)


