"""Fixtures of the FMU tests (the build itself, ``built``, is in tests/conftest.py)."""
from __future__ import annotations

import pytest

import build_fmus


@pytest.fixture(scope="session")
def core():
    """The project's core, imported privately (as build_fmus bundles it)."""
    return build_fmus.load_core()
