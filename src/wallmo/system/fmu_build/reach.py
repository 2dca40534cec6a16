"""Which core modules an FMU bundles: the ones its slave script and the shared helpers declare,
and what these import.

A slave (and the helpers) reaches the core only through the core object that load_core hands
it (``core.robot.plant.Plant``, ``self._core.operation.scenarios.get``), and names the modules it uses so in
one module-level tuple, ``CORE_MODULES = ("robot.params", "robot.plant")``: :func:`root_problems` holds
that tuple equal to the ``core.<name>`` uses in the file.  The bundle is these roots and every
core module they import relatively, directly or through each other (:func:`reached_core`).
All of it is read from the sources with ast; nothing is imported.
"""
from __future__ import annotations

import ast
import functools
from pathlib import Path
from typing import Iterable, NamedTuple

from .sources import CORE_SRC

#: The module-level tuple in which a slave script and the shared helpers name the core modules
#: they use as ``core.<name>`` (``CORE_MODULES = ("robot.params", "robot.plant")``): the roots of a bundle.
#: The host-side modules (simulation, analysis, arrays, study, cli, system/) use numpy, fmpy
#: and more; a bundle that reaches one is refused.
CORE_MODULES = "CORE_MODULES"
#: How the slaves and the helpers hold the core object (what load_core returns): a name ``core``
#: or the attribute ``self._core``.
CORE_NAME, CORE_ATTRIBUTE = "core", "_core"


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


def _is_core(node: ast.AST) -> bool:
    """Whether ``node`` is the core object: the name CORE_NAME or ``self.<CORE_ATTRIBUTE>``."""
    return ((isinstance(node, ast.Name) and node.id == CORE_NAME)
            or (isinstance(node, ast.Attribute) and node.attr == CORE_ATTRIBUTE
                and isinstance(node.value, ast.Name) and node.value.id == "self"))


def core_uses(tree: ast.AST) -> dict[str, int]:
    """{dotted name: first line} of each use of the core object in ``tree``, as far as the
    attributes go: ``core.robot.params.DEFAULT`` gives ``"robot.params.DEFAULT"``."""
    attributes = [node for node in ast.walk(tree) if isinstance(node, ast.Attribute)]
    inner = {id(node.value) for node in attributes}
    uses: dict[str, int] = {}
    for node in attributes:
        if id(node) in inner:
            continue
        names, base = [], node
        while isinstance(base, ast.Attribute) and not _is_core(base):
            names.append(base.attr)
            base = base.value
        if names and _is_core(base):
            name = ".".join(reversed(names))
            uses[name] = min(node.lineno, uses.get(name, node.lineno))
    return uses


def _module_of(use: str, core_src: Path) -> str:
    """The deepest core module a use of the core object (core_uses) names, else the use itself."""
    parts = use.split(".")
    return next((".".join(parts[:n]) for n in range(len(parts), 0, -1)
                 if module_file(".".join(parts[:n]), core_src) is not None), use)


def _covers(module: str, use: str) -> bool:
    """Whether the use ``use`` of the core object (core_uses) reaches into ``module``."""
    return use == module or use.startswith(module + ".")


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
    problems = [f"{where}:{line}: uses core.{_module_of(name, core_src)}, which its {CORE_MODULES} does not "
                f"declare: the FMU bundles only the core modules declared there and what they import"
                for name, line in sorted(refs.uses.items(), key=lambda x: x[1])
                if not any(_covers(root, name) for root in roots)]
    problems += [f"{where}: {CORE_MODULES} declares {name!r}, which it never uses as core.{name}"
                 for name in roots if not any(_covers(name, use) for use in refs.uses)]
    problems += [f"{where}: {CORE_MODULES} declares {name!r}, which is not a module of the core ({core_src})"
                 for name in roots if module_file(name, core_src) is None]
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
