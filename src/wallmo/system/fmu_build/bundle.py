"""What goes into an FMU's resources/: the bundled core, the shared helpers, the staged slave.

The FMUs' Python code may import only the standard library (and the slaves pythonfmu, which
pythonfmu bundles itself): :func:`import_problems` finds every other import, and the build
refuses to bundle such code.  The core modules the FMUs run (BUNDLED_CORE) are copied under
a package file of their own (BUNDLE_INIT) into ``resources/_wallmo_core``; the shared
helpers go beside the slave script under a private, content-derived name
(:func:`support_module_name`), and the slave's one import of them is rewritten in the
staged copy (:func:`stage_slave_source`).
"""
from __future__ import annotations

import ast
import hashlib
import re
import sys
from pathlib import Path
from typing import Iterable

from .sources import CORE_SRC, SUPPORT, SUPPORT_MODULE

#: How the one line of a slave that imports SUPPORT starts (rewritten in the staged copy).
SUPPORT_IMPORT = f"from {SUPPORT_MODULE} import "
#: Any import statement of SUPPORT_MODULE (there must be just the one, SUPPORT_IMPORT).
_ANY_SUPPORT_IMPORT = re.compile(rf"^[ \t]*(?:from|import)[ \t]+{SUPPORT_MODULE}\b", re.M)
#: The folder of resources/ holding the bundled core; the shared helpers find it by their
#: own CORE_DIR, which support_problems holds equal to this.
CORE_DIR = "_wallmo_core"
#: The core modules (src/wallmo/<name>.py) the FMUs run, and all that is bundled of the core:
#: the plant and its drives, the controller with its path speed and joint-limit guard, the
#: joystick, the scenarios (the FMUs' defaults) and what these import.  The host-side
#: modules (simulation, analysis, arrays, study, cli, system/) use numpy, fmpy and more.
BUNDLED_CORE = ("params", "signals", "state", "kinematics", "dynamics", "drives", "plant", "primitives",
                "pathspeed", "limits", "payload", "strategies", "prediction", "controller", "joystick", "operator", "scenarios")
#: The bundle's package file: the package's own __init__.py exports the host-side
#: simulation (numpy), which no FMU runs.
BUNDLE_INIT = (b'"""The WallMo core modules an FMU runs, bundled by build_fmus.py '
               b'(standard library only)."""\n')
#: Top-level modules the slave scripts and their shared helpers may import besides the
#: standard library (pythonfmu bundles itself in every FMU's resources/).
SLAVE_IMPORTS = frozenset({"pythonfmu", SUPPORT_MODULE})


def import_problems(source: bytes, where: str, bundled: Iterable[str] | None = None,
                    allowed: Iterable[str] = (), dynamic: bool = False,
                    package: tuple[str, ...] = ()) -> list[str]:
    """Why the Python ``source`` (from file ``where``) cannot run in an FMU: one
    "file:line: ..." message per import it makes, anywhere in the file (inside functions
    too), of a module outside the standard library (sys.stdlib_module_names) and the
    top-level names ``allowed``.

    ``bundled``: the dotted names, relative to the bundle, of the modules a relative
    import may name (None: no relative import allowed); ``package``: the subpackage of
    the bundle the file is in (() for a top-level module).  ``dynamic``: allow
    ``importlib.import_module`` / ``__import__`` with a computed name; else only a
    literal name, which is checked like an import.
    """
    stdlib = sys.stdlib_module_names | set(allowed)
    siblings = None if bundled is None else set(bundled)
    problems = []
    try:
        tree = ast.parse(source, filename=where)
    except SyntaxError as e:
        return [f"{where}:{e.lineno}: cannot be parsed: {e.msg}"]

    def absolute(name: str, line: int) -> None:
        top = name.split(".")[0]
        if top not in stdlib:
            hint = (" (a core module imports its siblings relatively: the bundle is not named wallmo)"
                    if top == CORE_SRC.name else "")
            problems.append(f"{where}:{line}: imports {name!r}, which is not in the standard library: "
                            f"an FMU's Python code may import only the standard library"
                            f"{' and ' + ', '.join(sorted(allowed)) if allowed else ''}{hint}")

    def relative(level: int, names: list[str], line: int, text: str) -> None:
        if siblings is None or level - 1 > len(package):
            problems.append(f"{where}:{line}: {text!r} reaches outside the bundled modules")
            return
        base = package[:len(package) - (level - 1)]
        for name in (".".join(base + (n,)) for n in names):
            if name not in siblings:
                problems.append(f"{where}:{line}: imports the core module {name!r}, which is not bundled "
                                f"(wallmo.system.fmu_build.BUNDLED_CORE lists what the FMUs run)")

    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                absolute(alias.name, node.lineno)
        elif isinstance(node, ast.ImportFrom):
            if node.level == 0:
                absolute(node.module, node.lineno)
            else:
                names = [node.module] if node.module else [a.name for a in node.names]
                text = f"from {'.' * node.level}{node.module or ''} import {', '.join(a.name for a in node.names)}"
                relative(node.level, names, node.lineno, text)
        elif isinstance(node, ast.Call):
            f = node.func
            name = f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) else None
            if name not in ("__import__", "import_module"):
                continue
            arg = node.args[0] if node.args else None
            if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
                if arg.value.startswith("."):
                    level = len(arg.value) - len(arg.value.lstrip("."))
                    relative(level, [arg.value[level:]], node.lineno, f"{name}({arg.value!r})")
                else:
                    absolute(arg.value, node.lineno)
            elif not dynamic:
                problems.append(f"{where}:{node.lineno}: imports a module by a computed name, "
                                f"which the build cannot check")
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
    top-level ``CORE_DIR = "..."`` must be CORE_DIR."""
    values = [node.value.value for node in ast.parse(source, filename=where).body
              if isinstance(node, ast.Assign) and isinstance(node.value, ast.Constant)
              and any(isinstance(t, ast.Name) and t.id == "CORE_DIR" for t in node.targets)]
    if values != [CORE_DIR]:
        return [f"{where}: CORE_DIR is {values or 'missing'}, but the build bundles the core in {CORE_DIR!r}"]
    return []


def core_files(core_src: Path = CORE_SRC) -> list[tuple[str, bytes]]:
    """(relative path, bytes) of the bundled core, sorted: BUNDLED_CORE from ``core_src``
    under the package file BUNDLE_INIT.

    Raises ValueError if a module is missing, or if a bundled module imports anything but
    the standard library and the other bundled modules.
    """
    out = [("__init__.py", BUNDLE_INIT)]
    for name in BUNDLED_CORE:
        path = core_src / f"{name}.py"
        if (core_src / name / "__init__.py").is_file():          # a subpackage: all of its modules
            out += [(f.relative_to(core_src).as_posix(), f.read_bytes())
                    for f in sorted((core_src / name).glob("*.py"))]
        elif path.is_file():
            out.append((f"{name}.py", path.read_bytes()))
        else:
            raise ValueError(f"{core_src}: has no {name}.py (listed in wallmo.system.fmu_build.BUNDLED_CORE)")
    modules = {module_name(rel) for rel, _ in out}
    problems = [msg for rel, data in out
                for msg in import_problems(data, str(core_src / rel) if rel != "__init__.py" else
                                           "wallmo.system.fmu_build.BUNDLE_INIT", bundled=modules,
                                           package=tuple(rel.split("/")[:-1]))]
    refuse(problems)
    return sorted(out)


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


def core_bundle_id(core_src: Path = CORE_SRC) -> str:
    """Short hash of the bundled core's files (part of its private module name)."""
    return digest(x for rel, data in core_files(core_src) for x in (rel.encode(), data))[:16]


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


