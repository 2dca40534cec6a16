"""Fixtures shared by the FMU and system tests."""
from __future__ import annotations

import os
from pathlib import Path

import pytest

import build_fmus


@pytest.fixture(scope="session")
def built(tmp_path_factory) -> dict[str, Path]:
    """{model name or 'ssp': path} of a complete build, made once per session.

    Set WALLMO_FMU_BUILD to a folder to build there (and reuse it across runs);
    by default a fresh temporary folder is used.
    """
    out = os.environ.get("WALLMO_FMU_BUILD") or tmp_path_factory.mktemp("fmu_build")
    return build_fmus.build_all(out, sync_sources=False)
