"""Imports run one way: core -> FMU slaves -> system assembly -> Python API -> command line
(docs/architecture.md).

Read from the sources (ast), so a lazy import inside a function counts as much as one at the top.
"""
from __future__ import annotations

import ast
import functools
import subprocess
import sys
from pathlib import Path

import pytest

import wallmo

PACKAGE = Path(wallmo.__file__).resolve().parent
#: The one module that imports code from files: the FMU slave sources (fmus/, data the build
#: reads for the variable tables) and the core under its bundle name, as an FMU does.
FILE_LOADERS = {"system/fmu_build/loaders.py"}
#: Third-party modules the core may use (host side only; the FMUs' part is stdlib-only,
#: which the build checks); everything else (fmpy, lxml, matplotlib, scipy, ...) is the system's.
CORE_THIRD_PARTY = {"numpy"}
#: Calls and modules that run code from a file by its path.
LOAD_BY_PATH = {"spec_from_file_location", "SourceFileLoader", "SourcelessFileLoader", "run_path",
                "run_module", "exec", "execfile"}


# Parsed once per process: every parametrized case reads the whole package's trees, and
# parsing it again for each of the ~90 cases made this file take tens of seconds.  The trees
# are only read, never changed, so sharing them changes no result.
@functools.cache
def modules(folder: Path = PACKAGE) -> dict[str, ast.Module]:
    """Relative path -> parsed module of every .py file of the package (parsed once)."""
    return {p.relative_to(folder).as_posix(): ast.parse(p.read_bytes(), str(p))
            for p in sorted(folder.rglob("*.py"))}


#: The Python API on the system assembly: wallmo.run/compare/check_fmu and ``wallmo accept``.
API_MODULES = ("api.py", "acceptance/")


#: The console command's entry point, above the command line it runs: it takes Ctrl-C before
#: importing anything else (docs/interrupts.md).
ENTRY_MODULES = ("console.py", "__main__.py")


def layer(rel: str) -> str:
    """'entry', 'cli', 'api', 'system' or 'core' for a file of the package."""
    if rel in ENTRY_MODULES:
        return "entry"
    if rel == "cli.py":
        return "cli"
    if rel.startswith(API_MODULES):
        return "api"
    return "system" if rel.startswith("system/") else "core"


def imported(rel: str, tree: ast.Module) -> set[str]:
    """The absolute dotted names a module imports (relative imports resolved within wallmo)."""
    package = ["wallmo", *rel.split("/")[:-1]]
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = package[:len(package) - node.level + 1] if node.level else []
            head = ".".join(base + ([node.module] if node.module else []))
            out |= {head} if node.module else {f"{head}.{a.name}" for a in node.names}
    return out


def layer_of_import(name: str) -> str | None:
    """The layer of an imported wallmo module, None for anything else."""
    parts = name.split(".")
    if parts[0] != "wallmo" or len(parts) == 1:
        return None
    if parts[1] in ("api", "acceptance"):
        return "api"
    if f"{parts[1]}.py" in ENTRY_MODULES:
        return "entry"
    return "cli" if parts[1] == "cli" else "system" if parts[1] == "system" else "core"


ORDER = {"core": 0, "system": 1, "api": 2, "cli": 3, "entry": 4}


@pytest.mark.parametrize("rel", sorted(modules()))
def test_imports_run_down_the_layers(rel):
    tree = modules()[rel]
    up = sorted(n for n in imported(rel, tree)
                if (lay := layer_of_import(n)) is not None and ORDER[lay] > ORDER[layer(rel)])
    assert not up, f"{rel} ({layer(rel)}) imports {up} from a layer above it"


def test_the_package_imports_nothing_until_a_name_is_used():
    """The one import up the layers: ``wallmo.run`` and the rest of :data:`wallmo.EXPORTS` come
    from the core or the API on first use, so that ``import wallmo`` (and the console command's
    entry point, before it takes Ctrl-C) loads neither numpy nor fmpy."""
    import wallmo

    assert {layer_of_import(f"wallmo.{m}") for m in wallmo.EXPORTS.values()} == {"core", "api"}
    code = "import sys, wallmo, wallmo.console; print(sorted({'numpy', 'fmpy', 'wallmo.api'} & set(sys.modules)))"
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert (p.returncode, p.stdout, p.stderr) == (0, "[]\n", "")


@pytest.mark.parametrize("rel", sorted(r for r in modules() if layer(r) == "core"))
def test_the_core_uses_the_standard_library_and_numpy_only(rel):
    tops = {n.split(".")[0] for n in imported(rel, modules()[rel])}
    assert tops <= sys.stdlib_module_names | CORE_THIRD_PARTY | {"wallmo"}, rel


def loads_by_path(tree: ast.Module) -> list[int]:
    """Lines that import or run code from a file by its path (or import runpy)."""
    lines = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            f = node.func
            name = f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) else None
            if name in LOAD_BY_PATH:
                lines.append(node.lineno)
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            names = [a.name for a in node.names] + ([node.module] if getattr(node, "module", None) else [])
            if any(n.split(".")[0] == "runpy" or n in LOAD_BY_PATH for n in names):
                lines.append(node.lineno)
    return lines


def test_nothing_in_the_package_loads_a_file_by_path():
    found = {rel: lines for rel, tree in modules().items() if rel not in FILE_LOADERS
             and (lines := loads_by_path(tree))}
    assert found == {}


def test_the_scan_finds_loading_by_path():
    """The checks above can fail: the file loader is found, and so is an upward import."""
    assert loads_by_path(modules()["system/fmu_build/loaders.py"])
    assert loads_by_path(ast.parse("import runpy\n")) and loads_by_path(ast.parse("exec(open(p).read())\n"))
    assert imported("plant.py", ast.parse("from .system import run\n")) == {"wallmo.system"}
    assert imported("strategies/x.py", ast.parse("from ..system.ssp import NS\n")) == {"wallmo.system.ssp"}
    assert layer_of_import("wallmo.system.masters.run") == "system"
    assert layer_of_import("wallmo.api") == "api" and layer("acceptance/plugin.py") == "api"


def test_the_front_end_and_the_shared_helpers_agree_with_the_build_on_names():
    """CORE_DIR, DEFAULTS_FILE and the front end's file and variable names are typed in C and in
    the slaves' helpers as well as in the build: the build checks that they agree, and the check can fail."""
    from wallmo.system.fmu_build import fmi_status
    from wallmo.system.fmu_build import FMI_STATUS_SRC, SUPPORT, bundle

    c = FMI_STATUS_SRC.read_text()
    assert fmi_status.c_constant_problems(c) == []
    changed = c.replace(f'"{fmi_status.INNER_SUFFIX}"', '"_other.so"')
    assert changed != c and "INNER_SUFFIX" in " ".join(fmi_status.c_constant_problems(changed))
    support = SUPPORT.read_bytes()
    assert bundle.support_problems(support) == []
    changed = support.replace(f'CORE_DIR = "{bundle.CORE_DIR}"'.encode(), b'CORE_DIR = "_elsewhere"')
    assert changed != support and "CORE_DIR" in bundle.support_problems(changed)[0]
    changed = support.replace(f'DEFAULTS_FILE = "{bundle.DEFAULTS_FILE}"'.encode(), b'DEFAULTS_FILE = "x.json"')
    assert changed != support and "DEFAULTS_FILE" in bundle.support_problems(changed)[0]


def test_without_the_checkout_the_build_says_what_is_missing(monkeypatch, tmp_path):
    """An installation with neither a checkout's fmus/ nor a wheel's copy of it cannot build,
    and says so (one error that names the missing file and the way out) before it touches
    anything."""
    from wallmo.system import fmu_build
    from wallmo.system.fmu_build import sources
    from wallmo.system.fmu_build.sources import ProjectError

    monkeypatch.setattr(sources, "SUPPORT", tmp_path / "fmus" / "common" / "wallmo_fmu_support.py")
    with pytest.raises(ProjectError, match=r"wallmo_fmu_support\.py is missing.*pip install -e \."):
        fmu_build.build_all(tmp_path / "out")
    assert not (tmp_path / "out").exists()


#: The core by side of the system, and what each may import of the core (docs/architecture.md):
#: the arm knows nothing of control, control knows the arm, operation drives the control.
CORE_SIDES = {
    "robot": {"robot"},
    "control": {"robot", "control"},
    "operation": {"robot", "control", "operation"},
    "signals": set(),
    "simulation": {"robot", "control", "operation", "signals"},
    "analysis": {"robot", "control", "operation", "signals"},
    "__init__": set(),
}
#: The rooms of system/, and the other rooms each may import (docs/architecture.md).
ROOMS = {
    "presentation": set(),
    "ssp": set(),
    "masters": {"ssp", "presentation"},
    "fmu_build": {"ssp"},
    "export": {"fmu_build", "masters", "ssp"},
    "studies": {"masters", "presentation"},
}


def side(rel: str) -> str:
    """The side of a core file: its folder (robot, control, operation) or its module's name."""
    return rel.split("/")[0] if "/" in rel else rel.removesuffix(".py")


def room(rel: str) -> str | None:
    """The room of a file of system/ (None for system/__init__.py)."""
    parts = rel.split("/")
    return parts[1] if len(parts) > 2 else None


def wallmo_parts(name: str) -> list[str]:
    """The parts of an imported wallmo name below ``wallmo`` ([] for anything else)."""
    parts = name.split(".")
    return parts[1:] if parts[0] == "wallmo" else []


@pytest.mark.parametrize("rel", sorted(r for r in modules() if layer(r) == "core"))
def test_each_side_of_the_core_imports_only_the_sides_below_it(rel):
    assert side(rel) in CORE_SIDES, f"{rel}: a core module outside the sides of docs/architecture.md"
    allowed = CORE_SIDES[side(rel)] | {side(rel)}
    found = {parts[0] for n in imported(rel, modules()[rel]) if (parts := wallmo_parts(n))}
    assert found <= allowed, f"{rel} ({side(rel)}) imports {sorted(found - allowed)} of the core"


@pytest.mark.parametrize("rel", sorted(r for r in modules() if r.startswith("system/") and room(r)))
def test_each_room_of_system_imports_only_the_rooms_it_stands_on(rel):
    assert room(rel) in ROOMS, f"{rel}: a room of system/ that docs/architecture.md does not describe"
    allowed = ROOMS[room(rel)] | {room(rel)}
    found = {parts[1] for n in imported(rel, modules()[rel])
             if len(parts := wallmo_parts(n)) > 1 and parts[0] == "system"}
    assert found <= allowed, f"{rel} ({room(rel)}) imports the rooms {sorted(found - allowed)}"


def test_system_has_no_loose_modules():
    """Every module of system/ is in a room (the package file alone excepted)."""
    assert sorted(r for r in modules() if r.startswith("system/") and room(r) is None) == ["system/__init__.py"]


def import_graph(trees: dict[str, ast.Module]) -> dict[str, set[str]]:
    """Module -> the package modules it imports (lazy imports included).  ``from . import x``
    of a submodule x is an edge to x only: importing a submodule runs its package's file, but
    that never comes back to the importer unless the package file imports it, which is an edge
    of its own."""
    names = {}
    for rel in trees:
        parts = ["wallmo", *rel.removesuffix(".py").split("/")]
        names[rel] = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
    known = set(names.values())

    def resolve(n: str) -> str:
        while n and n not in known:
            n = n.rpartition(".")[0]
        return n

    graph = {}
    for rel, tree in trees.items():
        package = names[rel].split(".") if rel.endswith("__init__.py") else names[rel].split(".")[:-1]
        out = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                out |= {resolve(a.name) for a in node.names}
            elif isinstance(node, ast.ImportFrom):
                base = package[:len(package) - node.level + 1] if node.level else []
                head = ".".join(base + ([node.module] if node.module else []))
                subs = {f"{head}.{a.name}" for a in node.names}
                out |= {s for s in subs if s in known}
                if any(s not in known for s in subs):
                    out.add(resolve(head))
        graph[names[rel]] = out - {"", names[rel]}
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while not component or component[-1] != v:
                component.append(stack.pop())
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_no_module_imports_itself_back_through_others():
    assert cycles(import_graph(modules())) == []


def test_the_circle_check_finds_a_circle():
    """It can fail: a package file that imports a submodule which imports a name of the package
    file back is the circle the build once had (ProjectError)."""
    trees = {"system/fmu_build/__init__.py": ast.parse("from .sources import ROOT\n"),
             "system/fmu_build/sources.py": ast.parse("from .project import ProjectError\n"),
             "system/fmu_build/project.py": ast.parse("from . import build_all\n")}
    assert cycles(import_graph(trees)) == [["wallmo.system.fmu_build", "wallmo.system.fmu_build.project",
                                            "wallmo.system.fmu_build.sources"]]
    trees["system/fmu_build/sources.py"] = ast.parse("class ProjectError(RuntimeError): ...\n")
    trees["system/fmu_build/project.py"] = ast.parse("from . import build_all\nfrom .sources import ProjectError\n")
    assert cycles(import_graph(trees)) == []


def test_the_side_and_room_checks_can_fail():
    assert side("robot/plant.py") == "robot" and side("signals.py") == "signals"
    up = ast.parse("from ..control.limits import guard_path\n")
    assert {wallmo_parts(n)[0] for n in imported("robot/plant.py", up)} - CORE_SIDES["robot"] == {"control"}
    across = ast.parse("from ..masters.run import run_fmpy\n")
    found = {wallmo_parts(n)[1] for n in imported("system/fmu_build/x.py", across)}
    assert found - ROOMS["fmu_build"] - {"fmu_build"} == {"masters"}



#: What each FMU may bundle (docs/architecture.md), side by side: the side it runs and what that
#: side stands on, never a side above it.  A side maps to None (any of its modules) or to the only
#: modules allowed: the controller does not run the plant, and the joystick takes of the arm its
#: geometry alone and of control only the primitives its stick selects.
BUNDLES = {
    "WallMoPlant": {"robot": None},
    "WallMoController": {"robot": {"robot", "robot.params", "robot.state", "robot.kinematics",
                                   "robot.dynamics", "robot.drives"},
                         "control": None, "signals": None},
    "WallMoJoystick": {"robot": {"robot", "robot.params", "robot.kinematics", "robot.drives"},
                       "control": {"control", "control.primitives"}, "operation": None, "signals": None},
}


@pytest.mark.parametrize("model", sorted(BUNDLES))
def test_each_fmu_bundles_its_side_and_what_it_stands_on(model):
    """From the sources (no build): the modules the FMU's slave and the shared helpers reach."""
    from wallmo.system import fmu_build

    bundled = set(fmu_build.bundled_modules(model))
    assert bundled
    for module in sorted(bundled):
        side = module.split(".")[0]
        assert side in BUNDLES[model], f"{model} bundles {module}, of a side it may not carry"
        allowed = BUNDLES[model][side]
        assert allowed is None or module in allowed, f"{model} bundles {module}, which its side allows it not"
