"""The portable FMUs on Linux: the size of each part, the glibc each binary needs, and how long
fmi2Instantiate takes when it starts the FMU's own CPython.

    python -m bench.portable_linux [--out build/portable] [--runs 7]

It makes the portable build in ``--out`` (``fmu_build.build_all(..., portable=True)``) and writes
``bench/results/portable_linux.txt``:

* each FMU's zip size and, per part, its size in the zip (deflated) and unzipped;
* the glibc floor of every Linux binary in the FMU: the newest GLIBC_x.y version its dynamic
  symbol table (``objdump -T``) refers to;
* fmi2Instantiate of WallMoPlant, median of ``--runs`` fresh processes each:
  (a) the C test host with every libpython hidden (``unshare -rm``), so the FMU starts its own
      CPython: Python's start-up, the standard library from the zip, the slave's imports;
  (b) the same host and the default build's FMU, which starts the build's CPython (the
      tool-coupling FMU as it was);
  (c) fmpy in a Python process that is already running (the slave's imports only).
  The ratios a/b and a/c are printed; the budget is a <= 0.5 s.
"""
from __future__ import annotations

import argparse
import re
import statistics
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

from tests.native import host
from wallmo.system.fmu_build import fmi_status
from wallmo.system import fmu_build

RESULTS = Path(__file__).with_name("results") / "portable_linux.txt"
MODEL = "WallMoPlant"


def part(name: str, model: str) -> str:
    """Which part of the FMU the zip entry ``name`` is."""
    runtime = fmi_status.LINUX_RUNTIME + "/"
    if name.startswith(runtime):
        rest = name[len(runtime):]
        if rest.startswith("lib-dynload/"):
            return "linux64 runtime: extension modules (lib-dynload/)"
        if rest.startswith("deps/"):
            return f"linux64 runtime: {rest}"
        return f"linux64 runtime: {rest}"
    if name == f"binaries/linux64/{model}.so":
        return "linux64 front end"
    if name == f"binaries/linux64/{model}{fmi_status.INNER_SUFFIX}":
        return "linux64 pythonfmu library"
    if name.startswith("binaries/win64/"):
        return "win64 (all)"
    if name.startswith("resources/"):
        return "resources/ (slave, core, pythonfmu package)"
    return name


def sizes(fmu: Path, model: str) -> dict[str, tuple[int, int]]:
    """part -> (bytes in the zip, bytes unzipped)."""
    out: dict[str, tuple[int, int]] = {}
    with zipfile.ZipFile(fmu) as z:
        for info in z.infolist():
            key = part(info.filename, model)
            packed, size = out.get(key, (0, 0))
            out[key] = (packed + info.compress_size, size + info.file_size)
    return out


def glibc_floor(binary: Path) -> str:
    """The newest GLIBC_x.y that ``objdump -T`` shows ``binary`` refers to."""
    text = subprocess.run(["objdump", "-T", str(binary)], capture_output=True, text=True, check=True).stdout
    versions = {tuple(map(int, v.split("."))) for v in re.findall(r"\bGLIBC_(\d+\.\d+(?:\.\d+)?)\b", text)}
    return "GLIBC_" + ".".join(map(str, max(versions))) if versions else "none"


def instantiate_seconds(stderr: str) -> tuple[float, float]:
    """(wall, CPU) seconds of the host's fmi2Instantiate (its --times line)."""
    m = re.search(r"^times \S+ load [\d.]+ instantiate ([\d.]+) cpu ([\d.]+)", stderr, re.M)
    return float(m.group(1)), float(m.group(2))


def time_c_host(native: Path, fmu: Path, work: Path, runs: int,
                hide: list[str] | None) -> list[tuple[float, float]]:
    plan = host.alone_plan(MODEL, fmu, work / "fmu", work / "plan.txt", steps=1)
    times = []
    for _ in range(runs):
        p = (host.run_hidden(native, "--times", plan, work / "out.csv", cwd=work, hide=hide) if hide is not None
             else host.run(native, "--times", plan, work / "out.csv", cwd=work))
        if p.returncode != 0:
            raise RuntimeError(p.stderr)
        times.append(instantiate_seconds(p.stderr))
    return times


_FMPY = """
import sys, time
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave
md = read_model_description(sys.argv[1])
fmu = FMU2Slave(guid=md.guid, unzipDirectory=sys.argv[1], modelIdentifier=md.coSimulation.modelIdentifier,
                instanceName="x")
t, c = time.perf_counter(), time.process_time()
fmu.instantiate()
print(time.perf_counter() - t, time.process_time() - c)
fmu.freeInstance()
"""


def time_fmpy(folder: Path, runs: int) -> list[tuple[float, float]]:
    out = []
    for _ in range(runs):
        p = subprocess.run([sys.executable, "-c", _FMPY, str(folder)], capture_output=True, text=True, check=True)
        wall, cpu = p.stdout.split()[-2:]
        out.append((float(wall), float(cpu)))
    return out


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="build/portable")
    ap.add_argument("--runs", type=int, default=7)
    args = ap.parse_args(argv)
    built = fmu_build.build_all(args.out, sync_sources=False, portable=True)
    default = fmu_build.build_all("build", sync_sources=False)
    lines = [f"# bench/portable_linux.py, {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, "
             f"CPython {sys.version.split()[0]}", ""]
    for model in fmu_build.SLAVES:
        lines.append(f"{model}.fmu: {built[model].stat().st_size} bytes")
        for key, (packed, size) in sorted(sizes(built[model], model).items()):
            lines.append(f"  {key:58s} {packed:>9d} in the zip {size:>9d} unzipped")
    with tempfile.TemporaryDirectory(prefix="wallmo_bench_") as tmp:
        work = Path(tmp)
        folder = host.unzip(built[MODEL], work / "unzipped")
        lines += ["", "glibc floor (objdump -T) of each Linux binary:"]
        for binary in sorted((folder / "binaries" / "linux64").rglob("*")):
            if binary.is_file() and binary.read_bytes()[:4] == b"\x7fELF":
                lines.append(f"  {binary.relative_to(folder).as_posix():70s} {glibc_floor(binary)}")
        native = host.compile_host(work / "wallmo_host")
        hide = host.machine_pythons() + host.system_libraries("libstdc++.so.6", "libgcc_s.so.1", "libz.so.1")
        (work / "a").mkdir()
        (work / "b").mkdir()
        a = time_c_host(native, built[MODEL], work / "a", args.runs, hide)
        b = time_c_host(native, default[MODEL], work / "b", args.runs, None)
        c = time_fmpy(folder, args.runs)
    load = Path("/proc/loadavg").read_text().split()[0]
    lines += ["", f"fmi2Instantiate of {MODEL}, median of {args.runs} fresh processes [s], wall and CPU "
              f"(load average {load} at the end):"]
    medians = {}
    for key, label, samples in (("a", "C host, no Python on the machine, the FMU's own CPython", a),
                                ("b", "C host, default build, the build's CPython started", b),
                                ("c", "fmpy, in a Python already running", c)):
        medians[key] = [statistics.median(x[i] for x in samples) for i in (0, 1)]
        lines.append(f"  ({key}) {label:58s} wall {medians[key][0]:.4f} CPU {medians[key][1]:.4f}")
    (wa, ca), (wb, cb), (wc, cc) = medians["a"], medians["b"], medians["c"]
    lines.append(f"  a/b: wall {wa / wb:.2f}, CPU {ca / cb:.2f}; a/c: wall {wa / wc:.2f}, CPU {ca / cc:.2f}; "
                 "budget a <= 0.5 s")
    text = "\n".join(lines) + "\n"
    RESULTS.write_text(text)
    print(text, end="")


if __name__ == "__main__":
    main()
