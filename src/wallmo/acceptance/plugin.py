"""The acceptance suite's pytest plugin (``-p wallmo.acceptance.plugin``): its options.

Options (each also an environment variable, which works without the plugin too):

    --wallmo-fmu COMPONENT=FILE   WALLMO_ACCEPT_FMU="controller=a.fmu plant=b.fmu"
    --wallmo-strategy NAME        WALLMO_ACCEPT_STRATEGY (default robust)
    --wallmo-master NAME          WALLMO_ACCEPT_MASTER (default fmpy)
    --wallmo-ssp FILE             WALLMO_ACCEPT_SSP (default: this checkout's build/WallMo.ssp)
    --wallmo-results DIR          WALLMO_ACCEPT_RESULTS (each case's result and failures)
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

OPTIONS = {"fmu": "WALLMO_ACCEPT_FMU", "strategy": "WALLMO_ACCEPT_STRATEGY", "master": "WALLMO_ACCEPT_MASTER",
           "ssp": "WALLMO_ACCEPT_SSP", "results": "WALLMO_ACCEPT_RESULTS"}
#: Longest a probe process may take [s].
PROBE_TIMEOUT = 300


def pytest_addoption(parser) -> None:
    group = parser.getgroup("wallmo", "wallmo acceptance suite")
    group.addoption("--wallmo-fmu", action="append", default=[], metavar="COMPONENT=FILE",
                    help="put this FMU in the place of the plant, controller or joystick (repeatable)")
    group.addoption("--wallmo-strategy", metavar="NAME",
                    help="strategy of our controller: nominal, paper or robust (default robust)")
    group.addoption("--wallmo-master", metavar="NAME", help="fmpy (default) or libcosim")
    group.addoption("--wallmo-ssp", metavar="FILE", help="the SSP (default: build/WallMo.ssp of this checkout)")
    group.addoption("--wallmo-results", metavar="DIR", help="write each case's result and failures here")


def _option(config, name: str, default: Any = None) -> Any:
    value = config.getoption(f"wallmo_{name}", default=None)
    if value in (None, []):
        value = os.environ.get(OPTIONS[name]) or default
        if name == "fmu" and isinstance(value, str):
            value = value.replace(";", " ").split()
    return value


@dataclass
class Bench:
    """What the suite runs on: the SSP, the substituted FMUs, the strategy and master."""

    ssp: Path
    fmus: dict[str, Path]
    strategy: str
    master: str
    results: Path | None
    #: where our component FMUs are unpacked from the SSP for the probes
    scratch: Path
    _bounds: dict | None = field(default=None, repr=False)

    @property
    def bounds(self) -> dict:
        """Time-optimal Lift times per payload (for the Lift-up strokes' length)."""
        if self._bounds is None:
            from ..system.studies.cases import PAYLOADS
            from ..system.studies.study import time_optimal_bounds
            self._bounds = time_optimal_bounds(PAYLOADS)
        return self._bounds

    def component_fmu(self, component: str) -> Path:
        """The FMU that plays ``component``: the candidate, else ours from the SSP."""
        if component in self.fmus:
            return self.fmus[component]
        from ..system.ssp.format import COMPONENTS

        path = self.scratch / f"{COMPONENTS[component]}.fmu"
        if not path.is_file():
            with zipfile.ZipFile(self.ssp) as zf:
                path.write_bytes(zf.read(f"resources/{COMPONENTS[component]}.fmu"))
        return path

    def probe(self, probe: str, component: str) -> list[str]:
        """Failures of a probe of ``component``'s FMU, run in its own process."""
        fmu = self.component_fmu(component)
        try:
            p = subprocess.run([sys.executable, "-m", "wallmo.acceptance.probe", probe, component, str(fmu)],
                               capture_output=True, text=True, timeout=PROBE_TIMEOUT)
        except subprocess.TimeoutExpired:
            return [f"{fmu.name}: the probe did not finish in {PROBE_TIMEOUT} s"]
        lines = p.stdout.strip().splitlines()
        if p.returncode != 0 or not lines:
            why = f"killed by signal {-p.returncode}" if p.returncode < 0 else f"exit status {p.returncode}"
            err = p.stderr.strip().splitlines()
            return [f"{fmu.name} crashed the process ({why})" + (f": {err[-1]}" if err else "")]
        return [f"{fmu.name}: {f}" for f in json.loads(lines[-1])["failures"]]

    def record(self, case_id: str, failures: list[str], result=None) -> None:
        """Write ``<case>.json`` (failures) and, for a run, ``<case>.csv`` into the results folder."""
        if self.results is None:
            return
        from ..analysis import PATH_ERROR_UNITS
        from ..signals import UNITS
        from ..system.masters.run import write_csv

        self.results.mkdir(parents=True, exist_ok=True)
        doc: dict[str, Any] = {"case": case_id, "failures": failures}
        if result is not None and len(result.data):
            csv = write_csv(result.table, self.results / f"{case_id}.csv", {**UNITS, **PATH_ERROR_UNITS})
            doc["csv"] = csv.name
        (self.results / f"{case_id}.json").write_text(json.dumps(doc, indent=1) + "\n")


def make_bench(config, scratch: Path) -> Bench:
    from ..system.masters.substitute import SubstitutionError, normalise, parse_fmu_option

    try:
        fmus = normalise(dict(parse_fmu_option(item) for item in _option(config, "fmu", [])))
    except SubstitutionError as e:
        raise pytest.UsageError(str(e)) from None
    ssp = _option(config, "ssp")
    if ssp is None:
        from ..api import default_ssp
        ssp = default_ssp()
    results = _option(config, "results")
    return Bench(Path(ssp), fmus, _option(config, "strategy", "robust"), _option(config, "master", "fmpy"),
                 Path(results) if results else None, scratch)


# pythonfmu 0.7.0's native FMU library can corrupt the heap while the interpreter tears down
# after FMUs ran in-process (a known pythonfmu problem): the session ends the process with its real
# exit status before that teardown.
_EXIT_STATUS: dict[str, int] = {}


def pytest_sessionfinish(session, exitstatus):
    _EXIT_STATUS["status"] = int(exitstatus)


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config):
    if "status" in _EXIT_STATUS:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(_EXIT_STATUS["status"])
