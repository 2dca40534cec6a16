"""Ctrl-C (SIGINT) in a process whose interpreter also runs the FMUs' Python slaves.

pythonfmu runs a slave's Python code in the host's interpreter, on the thread that made the
FMI call.  A KeyboardInterrupt raised there is caught by pythonfmu's C++ library: the call
fails (fmi2Instantiate returns NULL, fmi2DoStep gives fmi2Fatal, after which the instance's
Python objects are freed twice), so the interrupt is lost and the process may later abort.
So while FMU code may run (:func:`deferred`), SIGINT only marks the interrupt as pending,
and it is raised where no FMU code is on the stack: at a :func:`checkpoint` the masters call
between FMI calls (after each step, around each instantiation), or when the block ends.

Python runs signal handlers on the main thread only, and only while it runs Python code, so
a pending interrupt waits at most until the next checkpoint: one communication step.

The command line installs the handler for the whole process (:func:`install`); a Python
program that calls :func:`wallmo.run` keeps its own SIGINT handler, which :func:`deferred`
defers in the same way and calls at the checkpoint.  Standard library only, so that the
command line can install it before anything heavy is imported.
"""
from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator

#: The exit status of a command ended by Ctrl-C (128 + SIGINT, as a shell reports it), and
#: the one line it prints.
INTERRUPTED = 130
INTERRUPTED_LINE = "wallmo: interrupted"

#: The process's interrupt state, changed on the main thread only: how many deferred blocks
#: are open, whether an interrupt waits, and the handler it is handed to.
_state: dict = {"depth": 0, "pending": False, "handler": signal.default_int_handler}


def _on_main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


def _handler(signum: int, frame) -> None:
    if _state["depth"]:
        _state["pending"] = True
        return
    _state["handler"](signum, frame)


def _deliver() -> None:
    """Hand a pending interrupt to the handler it was taken from (by default: KeyboardInterrupt)."""
    if _state["pending"]:
        _state["pending"] = False
        _state["handler"](signal.SIGINT, None)


def install() -> None:
    """Make SIGINT raise KeyboardInterrupt for the rest of the process, deferred inside
    :func:`deferred`.  Taken even where the process started with SIGINT ignored (a shell's
    background job): the command line answers Ctrl-C in every phase alike."""
    if _on_main_thread():
        _state["handler"] = signal.default_int_handler
        signal.signal(signal.SIGINT, _handler)


@contextlib.contextmanager
def deferred() -> Iterator[None]:
    """A block in which SIGINT waits for a :func:`checkpoint` or the block's end: one in which
    FMU code may run on this thread.  Blocks nest; on other threads than the main one, a
    no-op.  A process that ignores SIGINT keeps ignoring it."""
    if not _on_main_thread():
        yield
        return
    current = signal.getsignal(signal.SIGINT)
    own = current is _handler
    if not own and not callable(current):       # SIG_IGN, or SIG_DFL (Python's handler removed)
        yield
        return
    if not own:
        _state["handler"] = current
        signal.signal(signal.SIGINT, _handler)
    _state["depth"] += 1
    try:
        yield
    finally:
        _state["depth"] -= 1
        if not own:
            signal.signal(signal.SIGINT, current)
        if not _state["depth"]:
            _deliver()


def checkpoint() -> None:
    """Raise a pending interrupt here: call it only where no FMU code is on the stack."""
    if _on_main_thread():
        _deliver()


def interrupted() -> bool:
    """Whether an interrupt waits (one taken inside :func:`deferred`, not yet raised)."""
    return _state["pending"]


@contextlib.contextmanager
def children_ignore_sigint() -> Iterator[None]:
    """Processes started inside never see SIGINT; an interrupt of this process inside waits
    until the block ends.

    Ctrl-C on a terminal goes to the whole process group: worker processes would each die
    with a traceback of their own (and leave semaphores behind), while this process, which
    the interrupt reaches too, ends them cleanly.  SIGINT is blocked on this thread while they
    start: a child keeps the blocked mask across fork and exec, and so do the threads started
    here (dask starts its workers from threads of its own).  Ignoring SIGINT instead would
    lose an interrupt of this process.  Another thread (numpy's BLAS threads, say) may still
    take the signal, so it is also deferred (:func:`deferred`).  Main thread only.
    """
    if not _on_main_thread():
        yield
        return
    from multiprocessing import resource_tracker

    resource_tracker.ensure_running()       # it unblocks SIGINT after it starts: start it first
    with deferred():
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            yield
        finally:
            signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


def hold() -> None:
    """From now on SIGINT only marks an interrupt (:func:`interrupted`), for the rest of the
    process: for its end, where nothing may raise into the interpreter's teardown."""
    _state["depth"] += 1
