"""The portable win64 FMUs measured: their sizes, fmi2Instantiate under wine, zig's warm compile.

    python -m bench.windows_portable [--out build/portable] [--runs 5]

Builds the portable FMUs (``fmu_build.build_all(out, portable=True)``) and prints, for each:
the FMU's size and the compressed size of each part of its binaries/win64; then, from the
Windows native host (tests/native/wallmo_host.c cross-compiled) under wine as the tests run it
(no Windows Python, wine's C++ runtime off), the time of LoadLibrary of the front end and of
fmi2Instantiate, which starts the bundled CPython, with the process's CPU time in it (median
of ``--runs`` fresh processes, each FMU alone; and the second and third FMU of the coupled SSP,
which find that CPython running); and the time of one warm zig compile of the Windows front
end.  Needs wine and zig.
"""
from __future__ import annotations

import argparse
import re
import statistics
import tempfile
import time
import zipfile
from pathlib import Path

from tests.native import host, wine as winelib
from wallmo.system.fmu_build import fmi_status
from wallmo.system import fmu_build
from wallmo.system.fmu_build.runtime_windows import RUNTIME_DIR

_TIMES = re.compile(r"^times (\S+) load ([\d.]+) instantiate ([\d.]+) cpu ([\d.]+)$", re.M)


def sizes(fmu: Path) -> list[tuple[str, int, int]]:
    """(part, bytes, compressed bytes) of the FMU's win64 parts and its other entries together."""
    parts: dict[str, list[int]] = {}
    with zipfile.ZipFile(fmu) as z:
        for info in z.infolist():
            name = info.filename
            if name.startswith(RUNTIME_DIR + "/"):
                key = "win64 runtime: " + name[len(RUNTIME_DIR) + 1:]
            elif name.startswith("binaries/win64/"):
                key = "win64: " + name[len("binaries/win64/"):]
            elif name.startswith("binaries/linux64/"):
                key = "linux64 (all)"
            else:
                key = "the rest (resources, modelDescription.xml, ...)"
            total = parts.setdefault(key, [0, 0])
            total[0] += info.file_size
            total[1] += info.compress_size
    return sorted(((k, a, b) for k, (a, b) in parts.items()), key=lambda r: -r[2])


def wine_times(wine, exe: Path, plan: Path, folder: Path, runs: int) -> dict[str, list[tuple[float, ...]]]:
    """FMU id -> (load, instantiate, the process's CPU time in fmi2Instantiate) seconds of each
    of ``runs`` fresh host processes."""
    wplan = winelib.windows_plan(plan, plan.with_suffix(".windows.txt"))
    out: dict[str, list[tuple[float, ...]]] = {}
    for _ in range(runs):
        p = wine.run(winelib.windows_path(exe), "--times", winelib.windows_path(wplan),
                     winelib.windows_path(folder / "out.csv"), cwd=folder, env=winelib.WINDOWS_AS_SHIPPED)
        if p.returncode != 0:
            raise RuntimeError(p.stderr[-3000:])
        for name, *seconds in _TIMES.findall(p.stderr):
            out.setdefault(name, []).append(tuple(map(float, seconds)))
    return out


def _line(got: list[tuple[float, ...]]) -> str:
    load, inst, cpu = (statistics.median(r[i] for r in got) for i in range(3))
    return (f"load {load:.3f}, fmi2Instantiate {inst:.3f} (range {min(r[1] for r in got):.3f} to "
            f"{max(r[1] for r in got):.3f}), its CPU time {cpu:.2f}")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="build/portable")
    ap.add_argument("--runs", type=int, default=5)
    args = ap.parse_args(argv)
    built = fmu_build.build_all(args.out, sync_sources=False, portable=True)
    for model in fmu_build.SLAVES:
        print(f"{model}.fmu: {built[model].stat().st_size / 1e6:.2f} MB")
        for part, raw, packed in sizes(built[model]):
            print(f"  {part:55s} {raw / 1e6:7.3f} MB  compressed {packed / 1e6:7.3f} MB")
    wine64 = winelib.wine()
    if wine64 is None:
        raise SystemExit("bench.windows_portable: wine is not installed")
    with tempfile.TemporaryDirectory(prefix="wallmo_bench_wine_") as tmp:
        tmp = Path(tmp)
        exe = winelib.compile_windows_host(tmp / "wallmo_host.exe")
        wine = winelib.Wine(wine64, winelib.cache_folder() / "wineprefix-bench")
        wine.start()
        try:
            print(f"under wine, median of {args.runs} fresh processes [s] (wall time; fmi2Instantiate's CPU time):")
            for model in fmu_build.SLAVES:
                plan = host.alone_plan(model, built[model], tmp / model, tmp / f"{model}.plan", steps=1)
                (got,) = wine_times(wine, exe, plan, tmp, args.runs).values()
                print(f"  {model} alone: {_line(got)} (starts the bundled CPython)")
            plan = host.ssp_plan(built["ssp"], "install", "nominal", tmp, tmp / "ssp.plan", n=1)
            for name, got in wine_times(wine, exe, plan, tmp, args.runs).items():
                print(f"  {name} in the SSP: {_line(got)}")
        finally:
            wine.stop()
    md = zipfile.ZipFile(built["WallMoPlant"]).read("modelDescription.xml")
    fmi_status.compile_library(fmu_build.FMI_STATUS_SRC, md, "win64")       # warm zig's cache
    t0 = time.perf_counter()
    fmi_status.compile_library(fmu_build.FMI_STATUS_SRC, md, "win64")
    print(f"zig: one warm compile of the Windows front end {time.perf_counter() - t0:.2f} s")


if __name__ == "__main__":
    main()
