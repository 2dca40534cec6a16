"""The CPython runtime a portable FMU carries, per platform (binaries/<platform>/...).

A portable FMU (``build_all(..., portable=True)``) runs where no Python is installed: each
platform's folder holds a CPython shared library, the part of its standard library the
bundle imports and the extension modules those imports need.  The front end picks it after
the host's own interpreter and ``WALLMO_PYTHON_LIBRARY`` (see fmus/common/wallmo_fmi2_status.c).
"""
from __future__ import annotations


def runtime_entries(platform: str) -> dict[str, bytes]:
    """FMU entries (zip name -> bytes) of the CPython runtime bundled for ``platform``
    ("linux64" or "win64"); {} where this build bundles none for it."""
    if platform not in ("linux64", "win64"):
        raise ValueError(f"no bundled runtime for platform {platform!r} (linux64, win64)")
    return {}


def runtime_id(platform: str) -> str:
    """What identifies the runtime bundled for ``platform`` (part of the FMU's input hash)."""
    return f"{platform}: no bundled runtime"
