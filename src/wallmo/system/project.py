"""Where the project's build lives, and building the FMUs on demand."""
from __future__ import annotations

from pathlib import Path


class ProjectError(RuntimeError):
    """The project checkout (needed to build FMUs) cannot be found."""


def ensure_built(root: Path | None = None, force: bool = False, rebuilt: list[str] | None = None
                 ) -> dict[str, Path]:
    """Build the FMUs and WallMo.ssp into <root>/build (default: the checkout this package is
    installed from) if anything changed; return their paths (the names of the files built are
    appended to ``rebuilt``).

    Raises ProjectError if the package is not installed from a checkout (no fmus/ to build from).
    """
    from .fmu_build import ROOT, build_all

    return build_all((root or ROOT) / "build", force=force, rebuilt=rebuilt)
