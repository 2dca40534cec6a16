"""Fixtures of the native hosts' Windows tests under wine (tests/native/wine.py)."""
from __future__ import annotations

from pathlib import Path

import pytest

from tests.native import host, wine as winelib


@pytest.fixture(scope="session")
def wine(worker_id):
    """A warm wine for the test run, its prefix in the cache folder (made once), one per
    pytest-xdist worker: a worker's wineserver -k at its end must not stop another's wine.
    One per session, not per module: with one per module, a run of the second module once gave
    no output at all, right after the first module had stopped the prefix's wineserver."""
    prefix = winelib.cache_folder() / f"wineprefix-{worker_id}"
    prefix.parent.mkdir(parents=True, exist_ok=True)
    w = winelib.Wine(winelib.wine(), prefix)
    w.start()
    yield w
    w.stop()


@pytest.fixture(scope="module")
def hosts(tmp_path_factory) -> tuple[Path, Path]:
    """The native host built for Linux and for Windows."""
    folder = tmp_path_factory.mktemp("hosts")
    return host.compile_host(folder / "wallmo_host"), winelib.compile_windows_host(folder / "wallmo_host.exe")
