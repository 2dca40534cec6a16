"""The CPython runtime bundled in a portable FMU's binaries/linux64 (not made yet: none)."""
from __future__ import annotations


def entries() -> dict[str, bytes]:
    """FMU entries (zip name -> bytes) of the bundled runtime."""
    return {}


def identity() -> str:
    """What identifies the bundled runtime (part of the FMU's input hash)."""
    return "none"
