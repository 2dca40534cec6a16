"""Importing, in the build's own process, the code an FMU runs but the host package is not.

This is the one module of the package that imports code from files: the slave scripts and
their shared helpers (sources in the checkout's fmus/, read for their variable tables) and
the core under its private bundle name (as an FMU imports it, so the host's ``wallmo`` is
untouched).  Nothing here loads a script of the project.
"""
from __future__ import annotations

import importlib
import importlib.machinery
import importlib.util
import sys
from pathlib import Path

from .bundle import BUNDLE_INIT, CORE_DIR, core_bundle_id, core_files, digest, module_name, support_module_name
from .sources import CORE_SRC, SUPPORT, SUPPORT_MODULE, slave_path


def _import_private(name: str, path: Path, package_dir: Path | None = None):
    """Import ``path`` as module ``name`` (a package if ``package_dir``), bypassing sys.path."""
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(
        name, path, submodule_search_locations=None if package_dir is None else [str(package_dir)])
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        sys.modules.pop(name, None)
        raise
    return module


def load_bundled_core(core_src: Path = CORE_SRC):
    """What any FMU bundles of the core (core_files) imported privately, as an FMU imports it:
    the package file BUNDLE_INIT over the modules of ``core_src`` (the host's ``wallmo`` is
    untouched)."""
    name = f"_wallmo_core_build_{core_bundle_id(None, core_src)}"
    if name not in sys.modules:
        spec = importlib.machinery.ModuleSpec(name, None, is_package=True)
        spec.submodule_search_locations = [str(core_src)]
        core = importlib.util.module_from_spec(spec)
        sys.modules[name] = core
        try:
            exec(compile(BUNDLE_INIT, f"<{CORE_DIR}/__init__.py>", "exec"), core.__dict__)
            for rel, _ in core_files(None, core_src):
                if rel != "__init__.py":
                    importlib.import_module(f"{name}.{module_name(rel)}")
        except BaseException:
            for key in [k for k in sys.modules if k == name or k.startswith(name + ".")]:
                del sys.modules[key]
            raise
    return sys.modules[name]


def load_support(path: Path = SUPPORT):
    """The shared helpers at ``path`` as the plain module ``wallmo_fmu_support`` the slaves
    import in the source tree: registered in sys.modules from the path (sys.path is left
    alone), again if the registered one is another file or has other content."""
    tag = support_module_name(path.read_bytes())
    module = sys.modules.get(SUPPORT_MODULE)
    if (module is None or getattr(module, "_wallmo_build_tag", None) != tag
            or Path(getattr(module, "__file__", "") or "").resolve() != path.resolve()):
        sys.modules.pop(SUPPORT_MODULE, None)
        module = _import_private(SUPPORT_MODULE, path)
        module._wallmo_build_tag = tag
    return module


def load_slave(model: str):
    """The slave module of ``model`` imported privately (needs pythonfmu, not the core)."""
    path = slave_path(model)
    load_support()
    tag = digest([path.read_bytes(), SUPPORT.read_bytes()])[:12]
    return _import_private(f"_wallmo_slave_{path.stem}_{tag}", path)


def variables(model: str, core=None) -> tuple:
    """The slave's variable table (name, type, causality, description, unit, min, max)."""
    return load_slave(model).variables(core if core is not None else load_bundled_core())


def initial_dependencies(model: str, core=None) -> dict[str, tuple[str, ...]]:
    """The slave's initial unknowns (output -> parameters), {} if it declares none."""
    deps = getattr(load_slave(model), "initial_dependencies", None)
    return {} if deps is None else deps(core if core is not None else load_bundled_core())


