"""Progress bars on a terminal (tqdm), and nothing at all when stderr is not one.

A long run (``wallmo run install --stop-time 60``) or a sweep would otherwise
print nothing for a long time.  The bars go to stderr, so a result piped from
stdout stays clean; tqdm leaves them out when stderr is not a terminal.
"""
from __future__ import annotations

import sys
from typing import Any


def _bar(total: int, desc: str, unit: str, stream=None, **kw: Any):
    from tqdm import tqdm

    stream = stream or sys.stderr
    # no bar unless the stream is a terminal (tqdm's own disable=None test sees its wrapper,
    # which is never one, in tqdm 4.70)
    terminal = bool(getattr(stream, "isatty", lambda: False)())
    return tqdm(total=total, desc=desc, unit=unit, file=stream, disable=not terminal, leave=False,
                dynamic_ncols=True, mininterval=0.2, **kw)


class RunProgress:
    """Context manager of one run's bar; ``update(k, n)`` after step k of n.  The bar goes to
    the stderr of the moment it is made (a run redirects stderr to collect the FMUs' messages)."""

    def __init__(self, desc: str):
        self._desc = desc
        self._stream = sys.stderr
        self._bar = None

    def update(self, k: int, n: int) -> None:
        if self._bar is None:
            self._bar = _bar(n, self._desc, "step", self._stream)
        self._bar.update(k - self._bar.n)

    def __enter__(self) -> "RunProgress":
        return self

    def __exit__(self, *exc) -> None:
        if self._bar is not None:
            self._bar.close()


def case_bar(total: int):
    """A bar of a sweep's cases, shown at 0 % from the start (update(1) per finished case)."""
    bar = _bar(total, "sweep", "case")
    bar.refresh()
    return bar
