"""`wallmo export DIR` once the compiler caches are warm, against its 60 s budget.

    python3 -m bench.export [--runs 3]

Each run is a fresh `python -m wallmo export` process into a new folder, timed in wall time and
the child processes' CPU time: "up to date" with the portable build as it is (the usual case),
"rebuilt" after the portable build's state file is removed, so that every FMU and the SSP are
built again (zig's cache, which holds the Windows compile, is kept: warm).  It also times what
the documentation adds to a build: rendering the three readmes in a fresh process, Python-Markdown's
import included (the one cost a fresh clone's first `wallmo run` pays for it).  Prints a table
and writes bench/results/export.json.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from wallmo.system.export import folder as export_mod
from wallmo.system.fmu_build import ROOT, STATE_FILE

#: The budget of one export with warm compiler caches [s].
BUDGET_S = 60.0
RESULTS = Path(__file__).resolve().parent / "results" / "export.json"


def timed(cmd: list[str]) -> tuple[float, float]:
    """(wall [s], CPU of the child [s]) of running ``cmd``; it must succeed."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if p.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed: {p.stderr.strip()}")
    return wall, (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)


def export_once(tmp: Path, rebuild: bool) -> tuple[float, float]:
    if rebuild:
        (ROOT / export_mod.PORTABLE_BUILD / STATE_FILE).unlink(missing_ok=True)
    out = Path(tempfile.mkdtemp(dir=tmp)) / "export"
    return timed([sys.executable, "-m", "wallmo", "export", str(out)])


def documentation_cost() -> tuple[float, float]:
    """Rendering the three readmes in a fresh process, the renderer's import included."""
    code = ("import time; t = time.perf_counter(); c = time.process_time(); "
            "from wallmo.system.fmu_build import READMES, index_html; "
            "[index_html(m, p.read_text(encoding='utf-8')) for m, p in READMES.items()]; "
            "print(time.perf_counter() - t, time.process_time() - c)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    return float(out[0]), float(out[1])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=3, help="timed runs of each kind (default 3)")
    args = ap.parse_args(argv)
    results: dict[str, list[tuple[float, float]]] = {"up to date": [], "rebuilt": []}
    with tempfile.TemporaryDirectory(prefix="wallmo_bench_export_") as tmp:
        print("warm-up export (builds what is missing; a new machine's first Windows compile takes minutes)",
              flush=True)
        warm = export_once(Path(tmp), rebuild=False)
        for _ in range(args.runs):
            for kind in results:
                results[kind].append(export_once(Path(tmp), rebuild=kind == "rebuilt"))
    doc = [documentation_cost() for _ in range(args.runs)]
    rows = {kind: {"wall_s": [w for w, _ in r], "cpu_s": [c for _, c in r]} for kind, r in results.items()}
    print(f"\nwarm-up: {warm[0]:.1f} s wall, {warm[1]:.1f} s CPU; load average {os.getloadavg()[0]:.1f}")
    print(f"{'export':<12} {'wall [s] (each run)':<28} {'median/budget':>13} {'CPU [s] median':>15}")
    for kind, r in rows.items():
        med = statistics.median(r["wall_s"])
        print(f"{kind:<12} {', '.join(f'{w:.1f}' for w in r['wall_s']):<28} {med / BUDGET_S:>13.2f} "
              f"{statistics.median(r['cpu_s']):>15.1f}")
    print(f"documentation of the three FMUs: {statistics.median(w for w, _ in doc) * 1e3:.0f} ms wall, "
          f"{statistics.median(c for _, c in doc) * 1e3:.0f} ms CPU (median of {len(doc)}, import included)")
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps({"budget_s": BUDGET_S, "warm_up": warm, "runs": rows,
                                   "documentation_s": doc, "load_average": os.getloadavg()[0]}, indent=1) + "\n")
    print(f"wrote {RESULTS}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
