"""Where the project's build lives, and building the FMUs on demand."""
from __future__ import annotations

from pathlib import Path


def ensure_built(root: Path | None = None, force: bool = False, rebuilt: list[str] | None = None
                 ) -> dict[str, Path]:
    """Build the FMUs and WallMo.ssp into <root>/build (default root: the checkout wallmo runs
    from, else an installed wallmo's folder in the per-user cache, fmu_build.BUILD_ROOT) if
    anything changed; return their paths (the names of the files built are appended to
    ``rebuilt``).

    Raises ProjectError if this wallmo has no FMU sources to build from (neither a checkout's
    fmus/ nor a wheel's copy of it).
    """
    from . import BUILD_ROOT, build_all

    return build_all((root or BUILD_ROOT) / "build", force=force, rebuilt=rebuilt)
