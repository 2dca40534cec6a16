"""Where the build finds what it reads: the core package, and the checkout's fmus/ and ssp/.

The slave scripts, their shared helpers and the C front end are sources of the project, not
modules of the package: the build reads them from the checkout this package is installed from
(``pip install -e .``, the package in ``<checkout>/src/wallmo``).  An installation without
the checkout has the core and the run-time code but cannot build FMUs (require_sources says so).
"""
from __future__ import annotations

from pathlib import Path

from ..project import ProjectError

#: The core package (src/wallmo), whose modules are bundled.
CORE_SRC = Path(__file__).resolve().parents[2]
#: The checkout holding fmus/ and ssp/, if the package is installed from one (src layout).
ROOT = CORE_SRC.parents[1]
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
#: wallmo.system.fmi_status).
FMI_STATUS_SRC = ROOT / "fmus" / "common" / "wallmo_fmi2_status.c"
#: The module name the slaves import SUPPORT by in the source tree.
SUPPORT_MODULE = "wallmo_fmu_support"


def require_sources() -> None:
    """Raise ProjectError unless the checkout's FMU sources are where the build reads them."""
    missing = [p for p in (*SLAVES.values(), SUPPORT, FMI_STATUS_SRC) if not p.is_file()]
    if missing:
        raise ProjectError(
            f"cannot build the FMUs: {missing[0]} is missing. The build reads the slave sources "
            f"(fmus/) of the checkout wallmo is installed from; this wallmo ({CORE_SRC}) is not "
            "in one. Install it from a checkout with `pip install -e .`, or pass --ssp FILE")


def slave_path(model: str) -> Path:
    """The slave script of ``model`` (a key of SLAVES)."""
    try:
        return SLAVES[model]
    except KeyError:
        raise ValueError(f"unknown model {model!r}; known: {', '.join(SLAVES)}") from None
