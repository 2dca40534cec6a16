"""Where the build finds what it reads (the core package, fmus/ and ssp/) and where it builds.

One rule: the FMU sources are the checkout's when wallmo runs from one (``pip install -e .``
or ``PYTHONPATH=src``: the package is ``<checkout>/src/wallmo`` and ``<checkout>/fmus`` is
there), else the copies a wheel carries as package data in ``wallmo/_sources`` (fmus/ and
ssp/ of the checkout it was built from, see pyproject.toml).  ROOT is the one of the two in
use, laid out alike, so that every path below is ROOT-relative either way.

A checkout builds into itself (``<checkout>/build``).  An installed wallmo cannot build into
site-packages: it builds into a folder of its own in the per-user cache
(``$XDG_CACHE_HOME/wallmo/<version>-<installation>``, the home of the downloads of
:mod:`.python_embed`), named by wallmo's version and a hash of where it is installed, so that
two versions, or two environments, never share a build.
"""
from __future__ import annotations

import hashlib
from pathlib import Path

from ... import __version__
from .python_embed import cache_folder


class ProjectError(RuntimeError):
    """The FMU sources (a checkout's fmus/, or a wheel's copy of it) cannot be found."""


#: The core package (src/wallmo), whose modules are bundled.
CORE_SRC = Path(__file__).resolve().parents[2]
#: The copies of fmus/ and ssp/ that a wheel installs as package data (none in a checkout).
PACKAGE_DATA = CORE_SRC / "_sources"


def checkout(core_src: Path = CORE_SRC) -> Path | None:
    """The checkout the package ``core_src`` is in (``<checkout>/src/wallmo`` beside
    ``<checkout>/fmus``), None for an installed package."""
    folder = core_src.parents[1]
    return folder if core_src.parent.name == "src" and (folder / "fmus").is_dir() else None


def installed_build_root(package_data: Path = PACKAGE_DATA) -> Path:
    """An installed wallmo's own folder in the per-user cache: ``<version>-<hash of where its
    package data is installed>``."""
    where = hashlib.sha256(str(package_data).encode()).hexdigest()[:12]
    return cache_folder() / f"{__version__}-{where}"


#: The checkout wallmo runs from, None for an installed wallmo.
CHECKOUT = checkout()
#: The folder holding the fmus/ and ssp/ the build reads: the checkout, else the package data.
ROOT = CHECKOUT or PACKAGE_DATA
#: The folder a relative build folder is in (``build``, ``build/portable``): the checkout, else
#: this installation's own folder in the per-user cache.
BUILD_ROOT = CHECKOUT or installed_build_root()
SSP_SRC = ROOT / "ssp"
#: Model name -> slave script.
SLAVES = {
    "WallMoPlant": ROOT / "fmus" / "plant" / "wallmo_plant.py",
    "WallMoController": ROOT / "fmus" / "controller" / "wallmo_controller.py",
    "WallMoJoystick": ROOT / "fmus" / "joystick" / "wallmo_joystick.py",
}
#: Model name -> its readme, rendered into the FMU as documentation/index.html.
READMES = {model: path.parent / "readme.md" for model, path in SLAVES.items()}
#: Helpers shared by the slaves: bundled beside the slave script (resources/) in every FMU,
#: under the private name bundle.support_module_name().
SUPPORT = ROOT / "fmus" / "common" / "wallmo_fmu_support.py"
#: FMI status front end (C), the FMUs' Linux binary in front of pythonfmu's: a slave's
#: logged error gives fmi2Error, and the FMI 2.0 state machine is enforced (see
#: wallmo.system.fmu_build.fmi_status).
FMI_STATUS_SRC = ROOT / "fmus" / "common" / "wallmo_fmi2_status.c"
#: The module name the slaves import SUPPORT by in the source tree.
SUPPORT_MODULE = "wallmo_fmu_support"


def require_sources() -> None:
    """Raise ProjectError unless the FMU sources are where the build reads them."""
    missing = [p for p in (*SLAVES.values(), SUPPORT, FMI_STATUS_SRC) if not p.is_file()]
    if missing:
        raise ProjectError(
            f"cannot build the FMUs: {missing[0]} is missing. The build reads the slave sources "
            f"(fmus/) of the checkout wallmo runs from, or their copies in the wheel it was installed "
            f"from; this wallmo ({CORE_SRC}) has neither. Reinstall it (`pip install .` in a checkout, "
            "or `pip install -e .`), or pass --ssp FILE")


def slave_path(model: str) -> Path:
    """The slave script of ``model`` (a key of SLAVES)."""
    try:
        return SLAVES[model]
    except KeyError:
        raise ValueError(f"unknown model {model!r}; known: {', '.join(SLAVES)}") from None
