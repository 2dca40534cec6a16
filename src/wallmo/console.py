"""The ``wallmo`` console command's entry point: :func:`script`.

It is a module of its own, with nothing but the standard library at the top, so that the
command takes Ctrl-C as one line and exit status 130 from its first moment: the handler is
installed before the command line, numpy, fmpy and the FMUs are imported.
"""
from __future__ import annotations

import atexit
import contextlib
import os
import sys

def script() -> None:
    """Run :func:`wallmo.cli.main`, then exit without interpreter teardown.

    pythonfmu 0.7.0's native FMU library can corrupt the heap while the interpreter
    tears down after FMUs ran in-process (an abort after a successful run, reported to
    pythonfmu), so the output is flushed and the process ends with main's status.  An
    interrupt at any moment, the end included, gives one line and status 130.
    """
    from .system.masters import interrupts
    from .system.masters.interrupts import INTERRUPTED, INTERRUPTED_LINE

    interrupts.install()
    try:
        from .cli import main

        status = main()
    except KeyboardInterrupt:           # one that came before main took charge of it
        print(INTERRUPTED_LINE, file=sys.stderr)
        status = INTERRUPTED
    except SystemExit as e:             # argparse's --help and usage errors
        status = e.code if isinstance(e.code, int) else (e.code is not None)
        if isinstance(e.code, str):
            print(e.code, file=sys.stderr)
    except BaseException:               # a bug: its traceback, and still no teardown
        import traceback

        traceback.print_exc()
        status = 1
    interrupts.hold()                   # the end: an interrupt now is only counted
    # what a normal exit runs before the teardown: multiprocessing's clean-up among it, which
    # tells its resource tracker of the semaphores a sweep's cluster made (else the tracker
    # warns of "leaked semaphore objects" after a sweep cut short)
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(OSError):   # e.g. a closed pipe
            stream.flush()
    if interrupts.interrupted() and status != INTERRUPTED:
        with contextlib.suppress(OSError):
            print(INTERRUPTED_LINE, file=sys.stderr, flush=True)
        status = INTERRUPTED
    os._exit(status)
