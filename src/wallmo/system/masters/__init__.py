"""Running the SSP under the FMI masters (fmpy, libcosim), substituting users' FMUs.

:data:`MASTERS` is the one table of the masters a run can use: a new master is a module of this
room with a run function of :func:`wallmo.system.masters.run.run_fmpy`'s signature, and one
entry here (docs/architecture.md).  The table names modules rather than importing them, so that
asking for fmpy never imports libcosimpy.
"""
from __future__ import annotations

import importlib
import importlib.util
from typing import Callable, NamedTuple


class Master(NamedTuple):
    """A co-simulation master: the ``module`` of this room that runs it, its run ``function``,
    the package it ``needs`` beyond wallmo's dependencies (None: none), and whether it
    ``takes_setup`` (how the SSP is set up for a run: :data:`wallmo.system.masters.run.SETUPS`)."""

    module: str
    function: str
    needs: str | None = None
    takes_setup: bool = False


MASTERS = {
    "fmpy": Master("run", "run_fmpy", takes_setup=True),
    "libcosim": Master("cosim_libcosim", "run_libcosim", needs="libcosimpy"),
}


def run_function(name: str) -> Callable:
    """The run function of master ``name``.

    Raises ValueError (a one-line message) for an unknown master, or one whose package is not
    installed.
    """
    try:
        master = MASTERS[name]
    except KeyError:
        raise ValueError(f"master {name!r} is not one of {', '.join(MASTERS)}") from None
    if master.needs and importlib.util.find_spec(master.needs) is None:
        raise ValueError(f"master {name} needs the {master.needs} package (pip install {master.needs})")
    return getattr(importlib.import_module(f".{master.module}", __name__), master.function)
