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
    assert layer_of_import("wallmo.system.run") == "system"
    assert layer_of_import("wallmo.api") == "api" and layer("acceptance/plugin.py") == "api"


def test_the_front_end_and_the_shared_helpers_agree_with_the_build_on_names():
    """CORE_DIR, DEFAULTS_FILE and the front end's file and variable names are typed in C and in
    the slaves' helpers as well as in the build: the build checks that they agree, and the check can fail."""
    from wallmo.system import fmi_status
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
    from wallmo.system.project import ProjectError

    monkeypatch.setattr(sources, "SUPPORT", tmp_path / "fmus" / "common" / "wallmo_fmu_support.py")
    with pytest.raises(ProjectError, match=r"wallmo_fmu_support\.py is missing.*pip install -e \."):
        fmu_build.build_all(tmp_path / "out")
    assert not (tmp_path / "out").exists()
