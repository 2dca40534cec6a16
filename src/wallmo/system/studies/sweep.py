"""Parameter sweeps of the WallMo SSP on Dask: payload x scenario x strategy x step.

A sweep is a list of :class:`SweepCase` (a full grid, :func:`grid`, or a seeded
random sample, :func:`sample`).  :func:`run_sweep` runs every case as one fmpy
run of the SSP (:func:`wallmo.system.masters.run.run_fmpy`) on a dask.distributed
cluster: a LocalCluster of worker *processes* by default (pythonfmu FMUs hold
the GIL, so threads would not run cases in parallel), or any existing cluster
by its scheduler address.  The SSP travels to the workers as bytes, so they
need wallmo installed but no shared file system.

* A case that fails (a refused parameter, a discarded step, even a worker
  process that dies) becomes a row with ``status = "failed"`` and its error;
  the sweep goes on.
* pythonfmu 0.7.0's native library can corrupt the heap when an interpreter
  that ran FMUs is torn down (PythonFMU #228).  A worker process that ran a
  case therefore ends without that teardown (:func:`_exit_without_teardown`).

:func:`write_table` writes the rows as CSV (and Parquet if pyarrow is
installed); :func:`plot_summary` plots path error and time against payload.
"""
from __future__ import annotations

import csv
import hashlib
import logging
import math
import os
import random
import socket
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, Iterable, Sequence

from ...operation import scenarios
from ...robot.params import PAYLOAD_RANGE
from ..masters import MASTERS, interrupts, run_function
from ..presentation.text import error_line

#: Columns every row has, first in the table; the run's summary keys follow.
CASE_COLUMNS = ("index", "scenario", "strategy", "payload", "step", "h_int", "master")
RESULT_COLUMNS = ("status", "error", "wall_s", "worker")


@dataclass(frozen=True)
class SweepCase:
    """One run: scenario and strategy names, payload [kg], communication step [s], the
    plant's internal step [s] (None: the scenario's default, min(step, 1 ms)) and the
    co-simulation master ("fmpy" or "libcosim")."""

    index: int
    scenario: str
    strategy: str
    payload: float
    step: float
    h_int: float | None = None
    master: str = "fmpy"


def with_master(case: SweepCase, master: str) -> SweepCase:
    """``case`` run by ``master``."""
    return replace(case, master=master)


def grid(scenario_names: Sequence[str], strategies: Sequence[str], payloads: Sequence[float],
         steps: Sequence[float], h_int: float | None = None) -> list[SweepCase]:
    """Every combination, scenario outermost and step innermost."""
    cases = [(sc, st, float(m), float(h)) for sc in scenario_names for st in strategies
             for m in payloads for h in steps]
    return [SweepCase(i, *c, h_int) for i, c in enumerate(cases)]


def sample(n: int, scenario_names: Sequence[str], strategies: Sequence[str], steps: Sequence[float],
           seed: int = 0, payload_range: tuple[float, float] = PAYLOAD_RANGE,
           h_int: float | None = None) -> list[SweepCase]:
    """``n`` cases drawn with ``random.Random(seed)``: payload uniform in ``payload_range`` [kg],
    scenario, strategy and step uniformly from their lists."""
    rng = random.Random(seed)
    lo, hi = payload_range
    return [SweepCase(i, rng.choice(list(scenario_names)), rng.choice(list(strategies)),
                 round(rng.uniform(lo, hi), 3), float(rng.choice(list(steps))), h_int)
            for i in range(n)]


def even_payloads(n: int, payload_range: tuple[float, float] = PAYLOAD_RANGE) -> list[float]:
    """``n`` payloads [kg] evenly spaced over ``payload_range``, ends included."""
    lo, hi = payload_range
    if n < 1:
        raise ValueError(f"need at least 1 payload, got {n}")
    return [lo] if n == 1 else [lo + (hi - lo) * k / (n - 1) for k in range(n)]


# -- on a worker -----------------------------------------------------------------

_SSP_FILES: dict[str, Path] = {}


def _local_ssp(data: bytes) -> Path:
    """The SSP ``data`` as a file of this process (written once per content)."""
    key = hashlib.sha256(data).hexdigest()[:16]
    path = _SSP_FILES.get(key)
    if path is None or not path.is_file():
        folder = Path(tempfile.mkdtemp(prefix="wallmo_sweep_"))
        path = folder / f"WallMo_{key}.ssp"
        path.write_bytes(data)
        _SSP_FILES[key] = path
    return path


_GUARDED = []


def _exit_without_teardown() -> None:
    """Make this process end without interpreter teardown once it has run FMUs.

    Registered with atexit: when the worker process exits normally, the
    streams are flushed and the process ends at once (status 0), before the
    teardown in which pythonfmu 0.7.0's native library can corrupt the heap.
    """
    if _GUARDED:
        return
    import atexit

    def _exit_now() -> None:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
        os._exit(0)

    atexit.register(_exit_now)
    _GUARDED.append(True)


def _local_profile(text: str) -> Path:
    """A joystick CSV ``text`` as a file of this process (written once per content)."""
    key = hashlib.sha256(text.encode()).hexdigest()[:16]
    path = Path(tempfile.gettempdir()) / f"wallmo_sweep_profile_{os.getpid()}_{key}.csv"
    if not path.is_file():
        path.write_text(text, encoding="utf-8")
    return path


def run_case(case: SweepCase, ssp: bytes | str | os.PathLike, profile: str | None = None,
             setup: str = "worker") -> dict[str, Any]:
    """Run one case (in this process) and return its row; never raises.

    ``ssp`` is the packed SSP, as bytes or a path of this machine; ``profile`` the
    text of a joystick CSV that replaces the scenario's stick (None: the scenario's).
    ``setup`` (fmpy's cases; :data:`wallmo.system.masters.run.SETUPS`): "worker" reuses the SSP
    unpacked by an earlier case of this process, "legacy" sets every case up from scratch.
    The row holds the case, ``status`` ("ok" or "failed"), ``error`` (one line),
    ``wall_s`` (the run's wall time [s]), ``worker`` (host:pid) and the
    run's summary (see wallmo.analysis.summary; Lift adds its time to
    y0 + 0.3 m).
    """
    from ...analysis import lift_time

    _exit_without_teardown()
    row: dict[str, Any] = {**asdict(case), "status": "failed", "error": "", "wall_s": math.nan,
                           "worker": f"{socket.gethostname()}:{os.getpid()}"}
    t0 = time.perf_counter()
    try:
        path = _local_ssp(ssp) if isinstance(ssp, bytes) else Path(ssp)
        params: dict[str, Any] = {"payload": case.payload}
        if case.h_int is not None:
            params["h_int"] = case.h_int
        if profile is not None:
            params["profile"] = str(_local_profile(profile))
        if MASTERS[case.master].takes_setup:
            params["setup"] = setup
        run = run_function(case.master)(path, case.scenario, case.strategy, step=case.step, check=False,
                                   **params)
        row.update(run.summary)
        if case.scenario == "lift":
            row[scenarios.LIFT_TIME[0]] = lift_time(run.data)
        row["status"] = "ok"
    except Exception as e:          # every failure is a row, never a lost case
        row["error"] = error_line(e)
    row["wall_s"] = time.perf_counter() - t0
    return row


# -- on the client ---------------------------------------------------------------

def local_client(n_workers: int | None = None):
    """A dask.distributed Client on a new LocalCluster of ``n_workers`` single-threaded
    worker processes (default: one per CPU); its dashboard on a free port, its logs silenced."""
    from dask.distributed import Client, LocalCluster

    n = n_workers or os.cpu_count() or 1
    # silence_logs above CRITICAL: dask's own shutdown races (a heartbeat to a closing scheduler
    # after a good sweep; "Closed comm ... while trying to write", logged CRITICAL, after Ctrl-C)
    # would print tracebacks; a case's failure is in its row, a dead worker's too
    cluster = None
    try:
        with interrupts.children_ignore_sigint():
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                   dashboard_address=":0", silence_logs=logging.CRITICAL + 1)
        return Client(cluster)
    except BaseException:               # Ctrl-C while the workers started: they end too
        if cluster is not None:
            cluster.close()
        raise


def connect(scheduler: str | None = None, n_workers: int | None = None):
    """A Client of the existing cluster at ``scheduler`` (e.g. "tcp://host:8786"), or of a new
    LocalCluster (see :func:`local_client`) if it is None.  OSError if it cannot be reached
    within dask's connect timeout (``distributed.comm.timeouts.connect``)."""
    if scheduler is None:
        return local_client(n_workers)
    from dask.distributed import Client

    return Client(scheduler)


def close_client(client) -> None:
    """Close a client and, if it made it, its LocalCluster."""
    cluster = client.cluster
    client.close()
    if cluster is not None:
        cluster.close()


def run_sweep(cases: Sequence[SweepCase], ssp: str | os.PathLike, client, progress: bool = True,
              profile: str | None = None, setup: str = "worker") -> list[dict[str, Any]]:
    """Run ``cases`` on the cluster of ``client``; one row per case, in case order.

    The SSP (and ``profile``, a joystick CSV's text, if given) is sent to every
    worker once.  With ``progress`` a bar of the finished cases is shown on a
    terminal (stderr), from 0 %.  A case whose task itself failed (e.g. its
    worker process died three times) gets a failed row with the task's error.
    ``setup``: see :func:`run_case` ("legacy" only to measure what "worker" saves).
    """
    from dask.distributed import as_completed

    from ..presentation.progress import case_bar

    data = Path(ssp).read_bytes()
    # hash=False: a key of its own, so an earlier sweep's release of the same bytes cannot take it
    shared = client.scatter(data, broadcast=True, hash=False)
    futures = client.map(run_case, list(cases), ssp=shared, profile=profile, setup=setup, pure=False)
    bar = case_bar(len(futures)) if progress else None
    try:
        for _ in as_completed(futures, raise_errors=False):   # every future, finished or not
            if bar is not None:
                bar.update(1)
        if bar is not None:
            bar.refresh()       # the last cases may come within tqdm's refresh interval: show 100 %
    finally:
        if bar is not None:
            bar.close()
    rows = []
    for case, future in zip(cases, futures):
        if future.status == "finished":
            rows.append(future.result())
        else:
            rows.append({**asdict(case), "status": "failed", "wall_s": math.nan, "worker": "",
                         "error": _task_error(future)})
    return rows


def _task_error(future) -> str:
    """One line on why a task did not finish."""
    if future.status == "cancelled":
        return "cancelled by the cluster"
    try:
        return error_line(future.exception())
    except Exception as e:
        return error_line(e)


def columns(rows: Iterable[dict[str, Any]]) -> list[str]:
    """The table's columns: the case and result columns, then every other key, sorted."""
    rows = list(rows)
    fixed = [*CASE_COLUMNS, *RESULT_COLUMNS]
    extra = sorted({k for r in rows for k in r} - set(fixed))
    return fixed + extra


def write_table(rows: Sequence[dict[str, Any]], path: str | os.PathLike) -> list[Path]:
    """Write the rows as CSV at ``path`` and, if pyarrow is installed, as Parquet beside it
    (same name, .parquet).  Missing values are empty in the CSV, null in Parquet."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    cols = columns(rows)
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols, restval="")
        w.writeheader()
        w.writerows(rows)
    written = [path]
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return written
    table = pa.table({c: _arrow_column(pa, [r.get(c) for r in rows]) for c in cols})
    parquet = path.with_suffix(".parquet")
    pq.write_table(table, parquet)
    written.append(parquet)
    return written


def _missing(v: Any) -> bool:
    return v is None or (isinstance(v, float) and math.isnan(v))


def _arrow_column(pa, values: list):
    """One typed Arrow column: bool, float64 or (if any value is text) string; missing is null."""
    present = [v for v in values if not _missing(v)]
    if present and all(isinstance(v, bool) for v in present):
        kind, conv = pa.bool_(), bool
    elif all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in present):
        kind, conv = pa.float64(), float
    else:
        kind, conv = pa.string(), str
    return pa.array([None if _missing(v) else conv(v) for v in values], type=kind)


def read_table(path: str | os.PathLike) -> list[dict[str, Any]]:
    """Rows of a CSV written by :func:`write_table`, numbers as floats (empty: NaN)."""
    out = []
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            out.append({k: _number(v) for k, v in row.items()})
    return out


def _number(v: str) -> Any:
    if v == "":
        return math.nan
    try:
        return float(v)
    except ValueError:
        return v


#: Markers of the scenarios in the sweep plot, in order of their names.
_MARKERS = ("o", "s", "^", "D", "v", "P")


def plot_summary(rows: Sequence[dict[str, Any]], path: str | os.PathLike, title: str = "") -> Path:
    """Path error, Lift time (to y0 + 0.3 m) and wall time per case against payload.

    One line per scenario, strategy and step: colour by strategy, marker by scenario,
    line style by step.  A case that never reaches its Lift target (time inf) is drawn as
    an open marker on the panel's top edge; failed cases are counted in the title.
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = [r for r in rows if r.get("status") == "ok"]
    groups: dict[tuple, list] = {}
    for r in ok:
        groups.setdefault((r["scenario"], r["strategy"], float(r["step"])), []).append(r)
    colours = {s: f"C{i}" for i, s in enumerate(sorted({k[1] for k in groups}))}
    markers = {s: _MARKERS[i % len(_MARKERS)] for i, s in enumerate(sorted({k[0] for k in groups}))}
    styles = {h: ("-", "--", ":", "-.")[i % 4] for i, h in enumerate(sorted({k[2] for k in groups}))}
    panels = (("max_path_error_mm", "max path error [mm]"),
              scenarios.LIFT_TIME,
              ("wall_s", "wall time per case [s]"))
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.8))
    for ax, (key, label) in zip(axes, panels):
        never = []
        for (sc, st, h), rs in sorted(groups.items()):
            pts = sorted((float(r["payload"]), float(r.get(key, math.nan))) for r in rs)
            finite = [(m, v) for m, v in pts if math.isfinite(v)]
            never += [(m, sc, st) for m, v in pts if v == math.inf]
            if finite:
                ax.plot(*zip(*finite), styles[h], marker=markers[sc], color=colours[st],
                        label=f"{sc} {st} h={h * 1e3:g} ms")
        if never:               # on the top edge, whatever the data's scale
            edge = ax.get_xaxis_transform()
            for k, (m, sc, st) in enumerate(never):
                ax.plot(m, 0.97, markers[sc], mfc="none", mec=colours[st], ms=9, transform=edge,
                        clip_on=False,
                        label=f"never reaches {scenarios.LIFT_DISTANCE:g} m (top edge)" if k == 0 else None)
            ax.set_ylim(top=ax.get_ylim()[1] * 1.08)
        if key == "max_path_error_mm" and any(v > 0 for v in (r.get(key) for r in ok) if v == v):
            ax.set_yscale("log")        # errors span decades across strategies
        ax.set_xlabel("payload [kg]")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0] and (ax is axes[0] or never):
            ax.legend(fontsize=7)
    failed = len(rows) - len(ok)
    fig.suptitle((title + ": " if title else "") + f"{len(rows)} cases" + (f", {failed} failed" if failed else ""))
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def check_cases(cases: Sequence[SweepCase]) -> None:
    """Raise ValueError for a case the scenario refuses (unknown names, a step <= 0, ...),
    before any case runs, as its run resolves it; values only the FMUs check (e.g. the payload
    range) are left to the run."""
    from ..masters.resolved_scenario import resolve

    for c in cases:
        params: dict[str, Any] = {"payload": c.payload, "step": c.step}
        if c.h_int is not None:
            params["h_int"] = c.h_int
        resolve(c.scenario, c.strategy, params)
