"""Bit-identity of results between two checkouts (or two states of one): record, then compare.

::

    python -m bench.identical record DIR [--checkout PATH]   # results of this (or that) checkout
    python -m bench.identical compare DIR_A DIR_B            # every column of every case, exactly
    python -m bench.identical --base PATH [--keep DIR]       # record PATH and this checkout, compare

The cases: every study case (:func:`wallmo.system.studies.cases.cases`, its Lift-up length from the
time-optimal bound as the study takes it) and every step-study case, each with every strategy,
run by the core's numpy simulation; every scenario with every strategy on the SSP under fmpy;
and sweep-like SSP runs (a payload, a step or h_int given, so the joystick's profile question
arises; run as a sweep's worker runs them where the checkout can).  Each result is saved as ``.npy`` and compared field by field with ``np.array_equal``
(NaN equal to NaN, so only a changed bit pattern of a number differs).  ``--checkout`` runs this
same file with that checkout's ``src`` first on the path, so the code of the other checkout makes
the results (its own FMUs are built into its ``build/``).

Exit status: 0 identical, 1 a case or a column differs or is missing.
"""
from __future__ import annotations

import argparse
import inspect
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

#: Sweep-like SSP runs: (scenario, strategy, parameters).
SWEEP_RUNS = (
    ("lift", "nominal", dict(payload=40.0, step=0.5e-3)),
    ("lift", "paper", dict(payload=130.0)),
    ("slide", "robust", dict(payload=73.25, step=0.5e-3)),
    ("move", "paper", dict(payload=112.5, h_int=0.5e-3)),
    ("install", "robust", dict(payload=130.0)),
    ("hold", "nominal", dict(payload=90.0)),
)


def record(out: Path, quick: bool = False) -> int:
    """Write every case's result of the imported wallmo to ``out``; return the number of files."""
    import wallmo
    from wallmo.operation.scenarios import BUILDERS
    from wallmo.simulation import simulate, simulate_scenario
    from wallmo.system.studies.cases import STEP_CASES, STEPS, cases
    from wallmo.system.fmu_build.project import ensure_built
    from wallmo.system.masters.run import run_fmpy
    from wallmo.system.studies.study import STRATEGY_NAMES, time_optimal_bounds

    print(f"recording wallmo from {Path(wallmo.__file__).parent} into {out}", flush=True)
    (out / "core").mkdir(parents=True, exist_ok=True)
    (out / "ssp").mkdir(parents=True, exist_ok=True)
    n = 0
    study = cases()
    bounds = time_optimal_bounds(sorted({c.payload for c in study}))
    for case in study[:3] if quick else study:
        sc = case.scenario(bounds[case.payload]["free"])
        for strategy in STRATEGY_NAMES:
            np.save(out / "core" / f"study_{case.name}_{case.payload:g}kg_{strategy}.npy",
                    simulate_scenario(sc, strategy))
            n += 1
    for label, params in STEP_CASES.items():
        for step in STEPS[-2:] if quick else STEPS:
            for strategy in STRATEGY_NAMES:
                name = f"step_{label.replace(' ', '_').replace(chr(39), '')}_{step * 1e3:g}ms_{strategy}"
                np.save(out / "core" / f"{name}.npy", simulate("lift", strategy, step=step, **params))
                n += 1
    for scenario in BUILDERS:
        for strategy in STRATEGY_NAMES:
            np.save(out / "core" / f"scenario_{scenario}_{strategy}.npy", simulate(scenario, strategy))
            n += 1
    ssp = ensure_built()["ssp"]
    # the sweep-like runs as a sweep's worker runs them, where the checkout has that set-up
    worker = {"setup": "worker"} if "setup" in inspect.signature(run_fmpy).parameters else {}
    runs = ([(sc, st, {}, {}) for sc in BUILDERS for st in STRATEGY_NAMES]
            + [(sc, st, params, worker) for sc, st, params in SWEEP_RUNS])
    for scenario, strategy, params, how in runs[:4] if quick else runs:
        tag = "_".join(f"{k}{v:g}" for k, v in params.items())
        name = f"{scenario}_{strategy}" + (f"_{tag}" if tag else "")
        np.save(out / "ssp" / f"{name}.npy", run_fmpy(ssp, scenario, strategy, **params, **how).data)
        print(f"  ssp {name}", flush=True)
        n += 1
    if worker:
        from wallmo.system.masters.run import clear_worker_cache

        clear_worker_cache()            # the process ends with os._exit (see main)
    print(f"{n} results written", flush=True)
    return n


def record_checkout(checkout: Path, out: Path, quick: bool = False) -> None:
    """Record with the code of ``checkout`` (its src first on the path), in a child process."""
    env = dict(os.environ, PYTHONPATH=str(Path(checkout).resolve() / "src"))
    cmd = [sys.executable, str(Path(__file__).resolve()), "record", str(out)] + (["--quick"] if quick else [])
    subprocess.run(cmd, env=env, check=True, cwd=checkout)


def equal(a: np.ndarray, b: np.ndarray) -> list[str]:
    """Names of the fields (or a shape/dtype problem) in which a and b differ."""
    if a.dtype != b.dtype:
        return [f"dtype {a.dtype} != {b.dtype}"]
    if a.shape != b.shape:
        return [f"shape {a.shape} != {b.shape}"]
    out = []
    for f in a.dtype.names:
        x, y = a[f], b[f]
        same = np.array_equal(x, y, equal_nan=True) if x.dtype.kind == "f" else np.array_equal(x, y)
        if not same:
            rows = np.flatnonzero(~((x == y) | (np.isnan(x) & np.isnan(y)) if x.dtype.kind == "f" else x != y))
            out.append(f"{f} (first at row {rows[0] if len(rows) else '?'}, {len(rows)} rows)")
    return out


def compare(a_dir: Path, b_dir: Path) -> int:
    """Print the comparison of two recordings; return 0 if every case and column is identical."""
    a_files = {p.relative_to(a_dir) for p in a_dir.rglob("*.npy")}
    b_files = {p.relative_to(b_dir) for p in b_dir.rglob("*.npy")}
    bad = 0
    for rel in sorted(a_files ^ b_files):
        print(f"MISSING in {'B' if rel in a_files else 'A'}: {rel}")
        bad += 1
    columns = 0
    for rel in sorted(a_files & b_files):
        a, b = np.load(a_dir / rel), np.load(b_dir / rel)
        columns += len(a.dtype.names or ())
        diff = equal(a, b)
        if diff:
            print(f"DIFFERS {rel}: {', '.join(diff)}")
            bad += 1
    common = len(a_files & b_files)
    print(f"{common} cases, {columns} columns compared: "
          + ("all bit-identical" if bad == 0 else f"{bad} case(s) differ or are missing"))
    return 0 if bad == 0 else 1


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="command")
    rec = sub.add_parser("record", help="record every case's result into DIR")
    rec.add_argument("out", type=Path)
    rec.add_argument("--checkout", type=Path, help="record with this checkout's code")
    rec.add_argument("--quick", action="store_true", help="a few cases only (a smoke test)")
    cmp_ = sub.add_parser("compare", help="compare two recordings")
    cmp_.add_argument("a", type=Path)
    cmp_.add_argument("b", type=Path)
    ap.add_argument("--base", type=Path, help="record this checkout and BASE, then compare")
    ap.add_argument("--keep", type=Path, help="with --base: keep the recordings here")
    ap.add_argument("--quick", action="store_true", help="with --base: a few cases only")
    args = ap.parse_args(argv)
    if args.command == "record":
        if args.checkout is not None:
            record_checkout(args.checkout, args.out, args.quick)
        else:
            record(args.out, args.quick)
            # the FMUs ran in this process: end it without the interpreter teardown, in which
            # pythonfmu 0.7.0's library can corrupt the heap
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(0)
        return 0
    if args.command == "compare":
        return compare(args.a, args.b)
    if args.base is None:
        ap.error("give a command (record, compare) or --base PATH")
    root = args.keep or Path(tempfile.mkdtemp(prefix="wallmo_identical_"))
    record_checkout(args.base, root / "base", args.quick)
    record_checkout(Path(__file__).resolve().parents[1], root / "this", args.quick)
    return compare(root / "base", root / "this")


if __name__ == "__main__":
    sys.exit(main())
