"""The CPython runtime a portable FMU carries, per platform (binaries/<platform>/...).

A portable FMU (``build_all(..., portable=True)``) runs where no Python is installed: each
platform's folder holds a CPython shared library, the part of its standard library the
bundle imports and the extension modules those imports need.  The front end picks it after
the host's own interpreter and ``WALLMO_PYTHON_LIBRARY`` (see fmus/common/wallmo_fmi2_status.c).
Each platform's runtime is one module with ``entries()`` and ``identity()``.
"""
from __future__ import annotations

from types import ModuleType

from . import runtime_linux, runtime_windows

#: FMI platform name -> the module that makes its runtime.
PLATFORMS: dict[str, ModuleType] = {"linux64": runtime_linux, "win64": runtime_windows}


def _platform(platform: str) -> ModuleType:
    try:
        return PLATFORMS[platform]
    except KeyError:
        raise ValueError(f"no bundled runtime for platform {platform!r} ({', '.join(PLATFORMS)})") from None


def runtime_entries(platform: str) -> dict[str, bytes]:
    """FMU entries (zip name -> bytes) of the CPython runtime bundled for ``platform``."""
    return _platform(platform).entries()


def runtime_id(platform: str) -> str:
    """What identifies the runtime bundled for ``platform`` (part of the FMU's input hash)."""
    return _platform(platform).identity()
