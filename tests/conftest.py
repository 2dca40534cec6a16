"""Fixtures shared by the FMU and system tests."""
from __future__ import annotations

import os
from pathlib import Path

import pytest

from wallmo.system import fmu_build


@pytest.fixture(scope="session")
def built(tmp_path_factory, worker_id) -> dict[str, Path]:
    """{model name or 'ssp': path} of a complete build, made once per test run: the xdist
    workers share one folder (the build locks it, so the first one builds and the others
    find it up to date).

    Set WALLMO_FMU_BUILD to a folder to build there (and reuse it across runs);
    by default a fresh temporary folder is used.
    """
    out = os.environ.get("WALLMO_FMU_BUILD") or shared_folder(tmp_path_factory, worker_id) / "fmu_build"
    return fmu_build.build_all(out, sync_sources=False)


@pytest.fixture(scope="session")
def built_windows(tmp_path_factory, worker_id) -> dict[str, Path]:
    """As :func:`built`, with the Windows front end as each FMU's binaries/win64 (zig's first
    Windows compile on a machine takes minutes; zig keeps it in its cache)."""
    out = shared_folder(tmp_path_factory, worker_id) / "fmu_build_windows"
    return fmu_build.build_all(out, sync_sources=False, windows=True)


@pytest.fixture(scope="session")
def built_portable(tmp_path_factory, worker_id) -> dict[str, Path]:
    """As :func:`built`, a portable build: both front ends, each platform's CPython runtime
    bundled, nothing of the build machine recorded (the Windows front end is compiled by zig:
    minutes the first time on a machine)."""
    out = shared_folder(tmp_path_factory, worker_id) / "fmu_build_portable"
    return fmu_build.build_all(out, sync_sources=False, portable=True)


def shared_folder(tmp_path_factory, worker_id: str) -> Path:
    """The test run's temporary folder that every xdist worker sees."""
    base = tmp_path_factory.getbasetemp()
    return base if worker_id == "master" else base.parent


# pythonfmu 0.7.0's native FMU library can corrupt the heap while the interpreter tears
# down after FMUs ran in-process ("corrupted double-linked list", exit 134, about 1 run
# in 40 here, after every test has passed; PythonFMU issue #228 reports the same).  End
# the test process with its real exit status before that teardown (the acceptance suite's hooks).
from wallmo.acceptance.plugin import pytest_sessionfinish, pytest_unconfigure  # noqa: E402, F401


@pytest.fixture(autouse=True)
def sigint_left_as_it_was():
    """A test leaves this process's SIGINT as it found it (its handler, not blocked): the
    programs the next tests start inherit a blocked or ignored SIGINT, and their Ctrl-C tests
    would then wait for a run's end."""
    import signal

    before = signal.getsignal(signal.SIGINT), signal.SIGINT in signal.pthread_sigmask(signal.SIG_BLOCK, [])
    yield
    after = signal.getsignal(signal.SIGINT), signal.SIGINT in signal.pthread_sigmask(signal.SIG_BLOCK, [])
    assert after == before, f"SIGINT (handler, blocked) was {before}, the test left {after}"
