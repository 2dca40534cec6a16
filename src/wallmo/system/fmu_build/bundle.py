"""What goes into an FMU's resources/: the bundled core, the shared helpers, the staged slave.

The FMUs' Python code may import only the standard library (and the slaves pythonfmu, which
pythonfmu bundles itself): :func:`import_problems` finds every other import, and the build
refuses to bundle such code.  Each FMU bundles the core modules its slave reaches: the slave
and the shared helpers name the core modules they use as ``core.<name>`` in a module-level
tuple CORE_MODULES (checked against those uses: :func:`root_problems`), and the bundle is these
and what they import relatively, transitively (:func:`reached_core`).  They are copied under a
package file of their own (BUNDLE_INIT) into ``resources/_wallmo_core``, with the list of its
files (MANIFEST); the shared helpers go beside the slave script under a private,
content-derived name (:func:`support_module_name`), and the slave's one import of them is
rewritten in the staged copy (:func:`stage_slave_source`).
"""
from __future__ import annotations

import ast
import functools
import hashlib
import re
import sys
from pathlib import Path
from typing import Iterable, NamedTuple

from .sources import CORE_SRC, SLAVES, SUPPORT, SUPPORT_MODULE

#: How the one line of a slave that imports SUPPORT starts (rewritten in the staged copy).
SUPPORT_IMPORT = f"from {SUPPORT_MODULE} import "
#: Any import statement of SUPPORT_MODULE (there must be just the one, SUPPORT_IMPORT).
_ANY_SUPPORT_IMPORT = re.compile(rf"^[ \t]*(?:from|import)[ \t]+{SUPPORT_MODULE}\b", re.M)
#: The folder of resources/ holding the bundled core; the shared helpers find it by their
#: own CORE_DIR, which support_problems holds equal to this.
CORE_DIR = "_wallmo_core"
#: The module-level tuple in which a slave script and the shared helpers name the core modules
#: they use as ``core.<name>`` (``CORE_MODULES = ("params", "plant")``): the roots of a bundle.
#: The host-side modules (simulation, analysis, arrays, study, cli, system/) use numpy, fmpy
#: and more; a bundle that reaches one is refused.
CORE_MODULES = "CORE_MODULES"
#: How the slaves and the helpers hold the core object (what load_core returns): a name ``core``
#: or the attribute ``self._core``.
CORE_NAME, CORE_ATTRIBUTE = "core", "_core"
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


class Import(NamedTuple):
    """One import in a module's source."""
    line: int
    level: int | None        #: 0 absolute, n > 0 relative (n dots), None a computed name
    module: str              #: the module named ("" for ``from . import x``)
    fromlist: tuple[str, ...]
    text: str                #: how it reads, for messages

    def relative_names(self) -> list[str]:
        """The modules a relative import names, relative to its level: ``module``, or each
        name of ``from . import a, b``."""
        return [self.module] if self.module else list(self.fromlist)


def imports(tree: ast.AST) -> list[Import]:
    """Every import of ``tree``, anywhere (inside functions too), with the literal names of
    ``importlib.import_module`` / ``__import__`` calls."""
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [Import(node.lineno, 0, alias.name, (), f"import {alias.name}") for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            names = tuple(a.name for a in node.names)
            out.append(Import(node.lineno, node.level, node.module or "", names,
                              f"from {'.' * node.level}{node.module or ''} import {', '.join(names)}"))
        elif isinstance(node, ast.Call):
            f = node.func
            name = f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) else None
            if name not in ("__import__", "import_module"):
                continue
            arg = node.args[0] if node.args else None
            if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
                level = len(arg.value) - len(arg.value.lstrip("."))
                out.append(Import(node.lineno, level, arg.value[level:], (), f"{name}({arg.value!r})"))
            else:
                out.append(Import(node.lineno, None, "", (), name))
    return out


@functools.lru_cache(maxsize=512)
def imports_of(data: bytes, where: str) -> tuple[Import, ...]:
    """imports of the source ``data`` (file ``where``), parsed once per content (the build
    asks for each bundled module several times); raises SyntaxError."""
    return tuple(imports(ast.parse(data, filename=where)))


def resolve(level: int, names: Iterable[str], package: tuple[str, ...]) -> list[str] | None:
    """The dotted names, within the bundle, of ``names`` imported at relative ``level`` by a
    module of the bundle's subpackage ``package`` (() for a top-level module); None if the
    import reaches outside the bundle."""
    if level - 1 > len(package):
        return None
    base = package[:len(package) - (level - 1)]
    return [".".join(base + (n,)) for n in names]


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
            problems += [f"{where}:{imp.line}: imports the core module {name!r}, which is not bundled "
                         f"(a bundle holds the core modules its slave's {CORE_MODULES} reach)"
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


def _is_core(node: ast.AST) -> bool:
    """Whether ``node`` is the core object: the name CORE_NAME or ``self.<CORE_ATTRIBUTE>``."""
    return ((isinstance(node, ast.Name) and node.id == CORE_NAME)
            or (isinstance(node, ast.Attribute) and node.attr == CORE_ATTRIBUTE
                and isinstance(node.value, ast.Name) and node.value.id == "self"))


def core_uses(tree: ast.AST) -> dict[str, int]:
    """{name: first line} of each ``core.<name>`` (or ``self._core.<name>``) in ``tree``."""
    uses: dict[str, int] = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and _is_core(node.value):
            uses[node.attr] = min(node.lineno, uses.get(node.attr, node.lineno))
    return uses


def declared_core(tree: ast.Module) -> tuple[str, ...] | None:
    """The names of the module-level tuple CORE_MODULES of ``tree``, None if it has none;
    raises ValueError if it is not a literal tuple of strings."""
    nodes = [node for node in tree.body if isinstance(node, ast.Assign)
             and any(isinstance(t, ast.Name) and t.id == CORE_MODULES for t in node.targets)]
    if not nodes:
        return None
    try:
        value = ast.literal_eval(nodes[-1].value)
    except ValueError:
        value = None
    if len(nodes) > 1 or not (isinstance(value, tuple) and all(isinstance(v, str) for v in value)):
        raise ValueError(f"{CORE_MODULES} must be assigned once, a literal tuple of module names")
    return value


def module_file(name: str, core_src: Path = CORE_SRC) -> str | None:
    """The file, relative to ``core_src``, of the core module ``name`` (dotted, within the
    bundle): ``a/b.py`` or the package file ``a/b/__init__.py``; None if there is none."""
    path = name.replace(".", "/")
    for rel in (f"{path}.py", f"{path}/__init__.py"):
        if (core_src / rel).is_file():
            return rel
    return None


class CoreRefs(NamedTuple):
    """How a slave script or the shared helpers refer to the core."""
    declared: tuple[str, ...]    #: its CORE_MODULES (() if it has none)
    uses: dict[str, int]         #: core_uses
    computed: tuple[int, ...]    #: lines of a ``getattr(core, ...)``


@functools.lru_cache(maxsize=64)
def core_refs(source: bytes, where: str) -> CoreRefs:
    """CoreRefs of ``source`` (file ``where``), parsed once per content; raises SyntaxError, or
    ValueError if CORE_MODULES is not a literal tuple of names."""
    tree = ast.parse(source, filename=where)
    computed = tuple(node.lineno for node in ast.walk(tree) if isinstance(node, ast.Call)
                     and isinstance(node.func, ast.Name) and node.func.id == "getattr"
                     and node.args and _is_core(node.args[0]))
    return CoreRefs(declared_core(tree) or (), core_uses(tree), computed)


def root_problems(source: bytes, where: str, core_src: Path = CORE_SRC) -> tuple[list[str], list[str]]:
    """(roots, problems) of a slave script or the shared helpers ``source`` (file ``where``):
    the core modules its CORE_MODULES declares, and why they are not what it uses.  Each
    ``core.<name>`` it uses must be declared, each name declared must be used and be a module
    of ``core_src``, and the core is never reached by a computed name (``getattr(core, ...)``)."""
    try:
        refs = core_refs(source, where)
    except SyntaxError as e:
        return [], [f"{where}:{e.lineno}: cannot be parsed: {e.msg}"]
    except ValueError as e:
        return [], [f"{where}: {e}"]
    roots = list(refs.declared)
    problems = [f"{where}:{line}: uses core.{name}, which its {CORE_MODULES} does not declare: the FMU "
                f"bundles only the core modules declared there and what they import"
                for name, line in sorted(refs.uses.items(), key=lambda x: x[1]) if name not in roots]
    problems += [f"{where}: {CORE_MODULES} declares {name!r}, which it never uses as core.{name}"
                 for name in roots if name not in refs.uses]
    problems += [f"{where}: {CORE_MODULES} declares {name!r}, which is not a module of the core ({core_src})"
                 for name in roots if "." in name or module_file(name, core_src) is None]
    problems += [f"{where}:{line}: reaches the core by a computed name, which the build cannot check"
                 for line in refs.computed]
    return roots, problems


def reached_core(roots: dict[str, str], core_src: Path = CORE_SRC) -> dict[str, str]:
    """The core modules a bundle holds: the ``roots`` (module name -> why it is bundled) and
    every module of ``core_src`` they import relatively, directly or through each other, each
    with its parent packages and a ``from .package import module`` taking the submodule.
    Returns dotted name -> why it is bundled ("controller.py:25 imports it")."""
    why: dict[str, str] = {}
    todo: list[str] = []

    def add(name: str, reason: str) -> None:
        parts = name.split(".")
        for i in range(1, len(parts) + 1):
            dotted = ".".join(parts[:i])
            if dotted not in why and module_file(dotted, core_src) is not None:
                why[dotted] = reason
                todo.append(dotted)

    for name, reason in roots.items():
        add(name, reason)
    while todo:
        rel = module_file(todo.pop(), core_src)
        package = tuple(rel.split("/")[:-1])
        try:
            found = imports_of((core_src / rel).read_bytes(), str(core_src / rel))
        except SyntaxError:
            found = ()          # import_problems says so
        for imp in found:
            names = resolve(imp.level, imp.relative_names(), package) if imp.level else None
            for name in names or ():
                add(name, f"{rel}:{imp.line} imports it")
                for item in (imp.fromlist if imp.module else ()):
                    if module_file(f"{name}.{item}", core_src) is not None:
                        add(f"{name}.{item}", f"{rel}:{imp.line} imports it")
    return why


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


def core_files(model: str | None = None, core_src: Path = CORE_SRC,
               code: Iterable[tuple[str, bytes]] | None = None) -> list[tuple[str, bytes]]:
    """(relative path, bytes) of ``model``'s bundled core, sorted: the core modules that its
    ``code`` (default: :func:`fmu_code`) reaches in ``core_src``, under the package file
    BUNDLE_INIT (model None: what any FMU bundles).

    Raises ValueError if the code uses the core otherwise than it declares, or if a bundled
    module imports anything but the standard library and the other bundled modules (the
    message says why that module is bundled).
    """
    why = bundle_why(fmu_code(model) if code is None else code, core_src)
    out = [("__init__.py", BUNDLE_INIT)]
    out += [(rel, (core_src / rel).read_bytes()) for rel in (module_file(name, core_src) for name in why)]
    modules = {module_name(rel) for rel, _ in out}
    problems, reasons = [], []
    for rel, data in out:
        where = str(core_src / rel) if rel != "__init__.py" else "wallmo.system.fmu_build.BUNDLE_INIT"
        found = import_problems(data, where, bundled=modules, package=tuple(rel.split("/")[:-1]))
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


