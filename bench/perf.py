"""Cost of the WallMo co-simulation against fmpy's own floor, its scaling, and Dask sweeps.

    python3 -m bench.perf                      # everything, ~10 min on 2 cores
    python3 -m bench.perf --only floor profile # some sections; --quick for a smoke run

Sections (each prints its table, also kept in bench/results/perf.txt; every number
goes to bench/results/perf.json, the plots beside them):

* ``floor``: (a) the SSP's install scenario under fmpy's master at 1 ms, (b) the
  floor: the same SSP with no-op pythonfmu twins of the three FMUs
  (bench/noop.py: same variables, connectors, connections and parameters),
  (c) the core's pure-numpy simulation.  Medians of ``--repeats`` runs, run
  interleaved; ratios a/b and a/c, real-time factors (simulated s per wall s),
  the per-step cost with the set-up (unzip, instantiate) taken out, and (a)'s step
  split into the master (= b), the plant, controller and joystick core objects
  (replayed on (a)'s inputs) and the slaves' glue (the rest).  Also a
  and b on copies of the SSPs that keep only the connected connectors (what a
  recording option that trims the unconnected outputs would buy).
* ``profile``: the plant FMU alone, stepped by fmpy's own ``do_step`` on the
  inputs of run (a), against the core's Plant.step on the same inputs: the FMI
  overhead per step, and, by pyinstrument (cProfile if it is missing), the
  split of each into dynamics, drive solve, integrator and pose output, and
  slave glue and master/pythonfmu calls.
* ``scaling``: wall time of a, b and c for 10, 60 and 600 s of simulated time.
* ``steps``: cost and path error at 0.5, 1, 2 and 5 ms communication steps
  (plant internal step min(h, 1 ms)), a finer step grid of the Lift and Slide
  on the core to see where the Jacobi delay hurts the paper's law, and the
  accuracy/speed plot step_tradeoff.png.
* ``sweep``: 64 cases (seeded sample) on a LocalCluster: the per-case set-up runs had
  before against the worker's reuse (2 workers), and 1 against 2 workers; the per-case
  overhead (a case run for one step).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Callable

if __package__ in (None, ""):          # run as python3 bench/perf.py
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

from wallmo.system import fmu_build
import wallmo
from bench.noop import build_noop_ssp
from wallmo.operation import scenarios
from wallmo.analysis import summary
from wallmo.control.controller import STRATEGY_IDS
from wallmo.robot.plant import Plant
from wallmo.system.masters.resolved_scenario import resolve
from wallmo.system.masters.run import run_fmpy
from wallmo.system.ssp.format import NS, SSD_NAME, check_ssp, fmpy_parameter_set, read_zip, write_zip

ROOT = fmu_build.ROOT
RESULTS = ROOT / "bench" / "results"
INSTALL_ID = {v: k for k, v in scenarios.SCENARIO_IDS.items()}["install"]
#: Communication steps of the step table [s], and the plant's internal step cap there [s].
STEPS = (0.5e-3, 1e-3, 2e-3, 5e-3)
H_INT_CAP = 1e-3
#: The finer step grid for the Jacobi-delay question [s].
FINE_STEPS = (0.25e-3, 0.5e-3, 0.75e-3, 1e-3, 1.5e-3, 2e-3, 2.25e-3, 2.5e-3, 2.75e-3, 3e-3, 4e-3, 5e-3)
SCALING_TIMES = (10.0, 60.0, 600.0)


# -- running -----------------------------------------------------------------------

def install_values(**params: Any) -> dict[str, Any]:
    """fmpy parameter values of the install scenario (nominal).  The changes allowed here
    (step, stop_time, h_int, payload) leave its stick profile alone, so the joystick FMU's
    built-in install profile is the right one."""
    values = resolve("install", "nominal", params).values
    values.setdefault("joystick.scenario", INSTALL_ID)
    return values


def run_ssp(ssp: Path, step: float = scenarios.STEP, stop_time: float | None = None,
            **params: Any) -> tuple[float, float, np.ndarray]:
    """(wall time [s], CPU time of this process [s], fmpy's raw result) of the install scenario
    on ``ssp`` under fmpy's simulate_ssp, exactly n = stop_time / step steps (default: the
    scenario's stop time).  The FMUs run in this process, so the CPU time is all of the work."""
    from fmpy.ssp.simulation import simulate_ssp

    if stop_time is not None:
        params["stop_time"] = stop_time
    sc = scenarios.get("install", step=step, **params)
    n = int(round(sc.stop_time / step))
    pset = fmpy_parameter_set(install_values(step=step, **params))
    t0, c0 = time.perf_counter(), time.process_time()
    raw = simulate_ssp(str(ssp), stop_time=(n - 0.5) * step, step_size=step, parameter_set=pset)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    if len(raw) != n:
        raise RuntimeError(f"{ssp}: fmpy took {len(raw)} steps, expected {n}")
    return wall, cpu, raw


def run_core(step: float = scenarios.STEP, stop_time: float | None = None,
             **params: Any) -> tuple[float, float, np.ndarray]:
    """(wall time [s], CPU time [s], result) of the install scenario in the pure-numpy core."""
    if stop_time is not None:
        params["stop_time"] = stop_time
    t0, c0 = time.perf_counter(), time.process_time()
    data = wallmo.simulate("install", "nominal", step=step, **params)
    return time.perf_counter() - t0, time.process_time() - c0, data


def trim_ssp(ssp: Path, out: Path) -> Path:
    """A copy of ``ssp`` whose SSD keeps only the connectors that a connection uses (fmpy reads
    every declared connector at every step, so this is what a trimmed recording costs)."""
    from lxml import etree

    entries = read_zip(ssp)
    root = etree.fromstring(entries[SSD_NAME])
    used = set()
    for c in root.iterfind(".//ssd:Connections/ssd:Connection", NS):
        used.add((c.get("startElement"), c.get("startConnector")))
        used.add((c.get("endElement"), c.get("endConnector")))
    for comp in root.iterfind(".//ssd:Elements/ssd:Component", NS):
        for k in list(comp.iterfind("ssd:Connectors/ssd:Connector", NS)):
            if (comp.get("name"), k.get("name")) not in used:
                k.getparent().remove(k)
    entries[SSD_NAME] = etree.tostring(root, pretty_print=True, xml_declaration=True, encoding="UTF-8")
    write_zip(out, entries)
    problems = check_ssp(out)
    if problems:
        raise RuntimeError(f"{out}: " + "; ".join(problems))
    return out


def connector_count(ssp: Path) -> int:
    from lxml import etree

    root = etree.fromstring(read_zip(ssp)[SSD_NAME])
    return len(root.findall(".//ssd:Elements/ssd:Component/ssd:Connectors/ssd:Connector", NS))


def median(xs) -> float:
    return float(statistics.median(xs))


def _print(text: str = "") -> None:
    print(text, flush=True)


# -- (1) the floor -------------------------------------------------------------------

def section_floor(ssps: dict[str, Path], repeats: int) -> dict[str, Any]:
    """a, b, c (and the trimmed a and b): medians, ratios, real-time factors, per-step costs,
    in wall time and in this process's CPU time (the robust one when other jobs load the CPUs)."""
    sc = scenarios.get("install")
    n = int(round(sc.stop_time / sc.step))
    names = ("a", "b", "a_trim", "b_trim")
    runs: dict[str, dict[str, list[float]]] = {k: {"wall": [], "cpu": []} for k in (*names, "c")}
    setup: dict[str, dict[str, list[float]]] = {k: {"wall": [], "cpu": []} for k in names}

    def keep(store, key, wall, cpu):
        store[key]["wall"].append(wall)
        store[key]["cpu"].append(cpu)

    a_raw = ref = None
    for _ in range(repeats):
        for k in names:                 # interleaved, so that a change in load hits all alike
            wall, cpu, raw = run_ssp(ssps[k])
            keep(runs, k, wall, cpu)
            a_raw = raw if k == "a" else a_raw
            keep(setup, k, *run_ssp(ssps[k], stop_time=sc.step)[:2])      # one step: the set-up
        wall, cpu, ref = run_core()
        keep(runs, "c", wall, cpu)
    # (a) really did the work: it equals the core's simulation
    diff = max(float(np.max(np.abs(a_raw[f"plant.{f}"] - ref[f][1:]))) for f in ("q1", "q2", "q3"))
    cores = core_step_costs(a_raw, sc, repeats)
    out: dict[str, Any] = {"scenario": "install", "strategy": "nominal", "step_s": sc.step, "steps": n,
                           "simulated_s": n * sc.step, "repeats": repeats, "runs": runs, "setup": setup,
                           "connectors": {k: connector_count(ssps[k]) for k in names},
                           "a_vs_core_max_joint_diff": diff}
    for clock in ("wall", "cpu"):
        med = {k: median(v[clock]) for k, v in runs.items()}
        per_step = {k: (med[k] - median(setup[k][clock])) / (n - 1) for k in names}
        per_step["c"] = med["c"] / n
        out[clock] = {"median_s": med, "per_step_us": {k: v * 1e6 for k, v in per_step.items()},
                      "rtf": {k: n * sc.step / v for k, v in med.items()},
                      "a_over_b": med["a"] / med["b"], "a_over_c": med["a"] / med["c"],
                      "a_over_b_per_step": per_step["a"] / per_step["b"],
                      "a_trim_over_b_trim": med["a_trim"] / med["b_trim"],
                      "trim_saves_a": 1 - med["a_trim"] / med["a"],
                      "trim_saves_b": 1 - med["b_trim"] / med["b"],
                      "trim_saves_a_per_step_us": (per_step["a"] - per_step["a_trim"]) * 1e6}
    # (a)'s step = the master's (b: fmpy, pythonfmu, the FMI front end, an empty do_step) + each
    # core object's step + the slaves' glue (the rest: input checks, publishing, Inputs)
    cpu_step = out["cpu"]["per_step_us"]
    split = {"master (fmpy + pythonfmu, = b)": cpu_step["b"],
             "plant (core Plant.step)": cores["plant"], "controller (core Controller.step)": cores["controller"],
             "joystick (core stick step)": cores["joystick"]}
    split["slave glue (the rest of a)"] = cpu_step["a"] - sum(split.values())
    out["split_cpu_us_per_step"] = split
    out["replay_identical"] = cores["identical"]
    _print(f"\n== (1) the floor: install, {n} steps of {sc.step * 1e3:g} ms ({n * sc.step:g} s), "
           f"medians of {repeats} ==")
    _print(f"{'':26s}{'wall [s]':>9s}{'RTF':>7s}{'us/step':>9s}{'CPU [s]':>9s}{'RTF':>7s}{'us/step':>9s}"
           f"{'connectors':>12s}")
    labels = {"a": "(a) WallMo SSP, fmpy", "b": "(b) no-op floor, fmpy", "c": "(c) numpy core",
              "a_trim": "(a) connected only", "b_trim": "(b) connected only"}
    w, c = out["wall"], out["cpu"]
    for k in ("a", "b", "c", "a_trim", "b_trim"):
        conn = str(out["connectors"][k]) if k in out["connectors"] else "-"
        _print(f"{labels[k]:26s}{w['median_s'][k]:9.3f}{w['rtf'][k]:7.2f}{w['per_step_us'][k]:9.1f}"
               f"{c['median_s'][k]:9.3f}{c['rtf'][k]:7.2f}{c['per_step_us'][k]:9.1f}{conn:>12s}")
    for clock in ("wall", "cpu"):
        o = out[clock]
        _print(f"{clock:>4s}: a/b = {o['a_over_b']:.3f} (per step, set-up excluded: {o['a_over_b_per_step']:.3f}); "
               f"a/c = {o['a_over_c']:.2f}; trimmed a/b = {o['a_trim_over_b_trim']:.3f}; trimming saves "
               f"{o['trim_saves_a']:.0%} of a ({o['trim_saves_a_per_step_us']:.0f} us/step), "
               f"{o['trim_saves_b']:.0%} of b")
    _print(f"a against the core: max joint difference {diff:.1e}")
    _print(f"(a)'s step split, CPU us per step (core steps replayed on (a)'s recorded inputs; "
           f"their outputs equal (a)'s: {cores['identical']}):")
    for k, v in split.items():
        _print(f"  {k:40s}{v:8.1f}{v / cpu_step['a']:8.1%}")
    return out


def core_step_costs(raw: np.ndarray, sc: scenarios.Scenario, repeats: int) -> dict[str, Any]:
    """CPU us per step of each core object (Plant, Controller, the stick) replayed outside FMI on
    the inputs run (a) gave its FMU (fmpy's row k holds the connectors after step k, so the inputs
    of step k + 1; step 1's are 0.0), and whether the replay gives (a)'s outputs bit for bit."""
    from wallmo.control.controller import Controller, Inputs

    n, h = len(raw), sc.step
    t, times_of_steps = 0.0, []
    for _ in range(n):              # fmpy's communication points: it adds up the step
        times_of_steps.append(t)
        t += h

    def column(name: str) -> list:
        return [0.0] + raw[name][:-1].tolist()

    plant_u = list(zip(*(column(f"plant.qd_ref{i}") for i in (1, 2, 3))))
    c = {k: column(f"controller.{k}") for k in ("mode", "alpha", "knob", *(f"{s}{i}" for s in
                                                    ("q", "qd", "tau", "sat") for i in (1, 2, 3)))}
    ctrl_u = [Inputs(int(c["mode"][k]), c["alpha"][k], c["knob"][k],
                     (c["q1"][k], c["q2"][k], c["q3"][k]), (c["qd1"][k], c["qd2"][k], c["qd3"][k]),
                     (c["tau1"][k], c["tau2"][k], c["tau3"][k]),
                     (bool(c["sat1"][k]), bool(c["sat2"][k]), bool(c["sat3"][k]))) for k in range(n)]
    joy_u = list(zip(*(column(f"joystick.{k}") for k in ("x", "y", "theta"))))
    times: dict[str, list[float]] = {"plant": [], "controller": [], "joystick": []}
    outputs: dict[str, list] = {}
    for _ in range(repeats):
        plant = Plant(sc.q0, payload=sc.payload, h_int=sc.h_int)
        ctrl = Controller("nominal", s_max=sc.s_max)
        stick = sc.stick()
        stick.start(0.0)
        q, ref, joy = [], [], []
        c0 = time.process_time()
        for u in plant_u:
            plant.step(u, h)
            q.append(plant.q)
        c1 = time.process_time()
        for t, u in zip(times_of_steps, ctrl_u):
            ctrl.step(t, h, u)
            ref.append(ctrl.qd_ref)
        c2 = time.process_time()
        for t, u in zip(times_of_steps, joy_u):
            joy.append(stick.step(t, h, u))
        c3 = time.process_time()
        for key, dt in zip(times, (c1 - c0, c2 - c1, c3 - c2)):
            times[key].append(dt / n * 1e6)
        outputs = {"plant": q, "controller": ref, "joystick": joy}
    got = {"plant": np.array(outputs["plant"]), "controller": np.array(outputs["controller"]),
           "joystick": np.array([j[1] for j in outputs["joystick"]])}
    want = {"plant": np.stack([raw[f"plant.q{i}"] for i in (1, 2, 3)], axis=1),
            "controller": np.stack([raw[f"controller.qd_ref{i}"] for i in (1, 2, 3)], axis=1),
            "joystick": raw["joystick.alpha"]}
    identical = all(np.array_equal(got[k], want[k]) for k in got)
    return {**{k: median(v) for k, v in times.items()}, "identical": identical}


# -- (2) the plant's per-step cost ------------------------------------------------------

#: What the plant's per-step cost is split into: name -> (file path ending, function or functions).
PROFILE_KEYS = {
    "fmpy_do_step": ("fmpy/ssp/simulation.py", "do_step"),
    "slave_do_step": ("_wallmo_fmu_support", "do_step"),
    "plant_step": ("_wallmo_core/plant.py", "step"),
    "dynamics": ("_wallmo_core/dynamics.py", ("mass", "bias")),
    "drive_solve": ("_wallmo_core/drives.py", "solve_active"),   # also inside solve_drives
    "pose": ("_wallmo_core/kinematics.py", "forward"),
}


def _matches(path: str, func: str, key: tuple[str, str | tuple[str, ...]]) -> bool:
    names = key[1] if isinstance(key[1], tuple) else (key[1],)
    return func in names and (key[0] in path.replace(os.sep, "/"))


def profile_times(fn: Callable[[], None]) -> tuple[dict[str, float], str]:
    """Inclusive time [s] in each PROFILE_KEYS function while ``fn`` runs, and the profiler used."""
    try:
        from pyinstrument import Profiler
    except ImportError:
        Profiler = None
    if Profiler is None:
        import cProfile
        import pstats

        prof = cProfile.Profile()
        prof.runcall(fn)
        stats = pstats.Stats(prof).stats
        times = {k: 0.0 for k in PROFILE_KEYS}
        for (path, _, func), (_, _, _, ct, _) in stats.items():
            for k, key in PROFILE_KEYS.items():
                if _matches(path, func, key):
                    times[k] += ct
        return times, "cProfile"
    prof = Profiler(interval=5e-5)
    prof.start()
    fn()
    prof.stop()
    times = {k: 0.0 for k in PROFILE_KEYS}

    def walk(frame, inside: frozenset) -> None:
        hit = {k for k, key in PROFILE_KEYS.items()
               if k not in inside and _matches(frame.file_path or "", frame.function or "", key)}
        for k in hit:
            times[k] += frame.time
        for child in frame.children:
            walk(child, inside | hit)

    walk(prof.last_session.root_frame(), frozenset())
    return times, "pyinstrument"


def section_profile(ssp: Path, repeats: int) -> dict[str, Any]:
    """The plant FMU stepped alone by fmpy's do_step on run (a)'s inputs: per-step breakdown."""
    import shutil

    from fmpy import extract
    from fmpy.ssp.simulation import add_path, do_step, find_components, free_fmu, instantiate_fmu
    from fmpy.ssp.ssd import read_ssd

    sc = scenarios.get("install")
    h = sc.step
    raw = run_ssp(ssp)[2]
    refs = np.stack([raw[f"plant.qd_ref{i}"] for i in (1, 2, 3)], axis=1)
    # fmpy's row k holds the connector values after step k: the plant's inputs of step k + 1
    inputs = np.vstack([np.zeros((1, 3)), refs[:-1]]).tolist()
    ssd = read_ssd(str(ssp))
    add_path(ssd.system)
    plant = next(c for c in find_components(ssd.system) if c.name == "plant")
    conns = {c.name: c for c in plant.connectors}
    unzip = extract(str(ssp))
    pset = fmpy_parameter_set(install_values())

    def instantiate() -> None:
        for c in plant.connectors:
            c.value = 0.0
        instantiate_fmu(plant, unzip, 0.0, sc.stop_time, pset)

    def stepping() -> None:
        t = 0.0
        qd1, qd2, qd3 = conns["qd_ref1"], conns["qd_ref2"], conns["qd_ref3"]
        for u in inputs:
            qd1.value, qd2.value, qd3.value = u
            do_step(plant, t, h)
            t += h

    try:
        cpus = []
        for _ in range(repeats + 1):
            instantiate()
            c0 = time.process_time()
            stepping()
            cpus.append(time.process_time() - c0)
            free_fmu(plant)
        instantiate()
        times, profiler = profile_times(stepping)
        free_fmu(plant)
    finally:
        shutil.rmtree(unzip, ignore_errors=True)
    # the same steps on the core's Plant alone, no FMI
    core_cpus = []
    for _ in range(repeats):
        model = Plant(sc.q0, payload=sc.payload, h_int=sc.h_int)
        c0 = time.process_time()
        for u in inputs:
            model.step(u, h)
        core_cpus.append(time.process_time() - c0)
    n = len(inputs)
    fmu_us = median(cpus) / n * 1e6
    core_us = median(core_cpus) / n * 1e6
    fmi_us = fmu_us - core_us
    # inside each part, the profiler's proportions (it inflates Python calls, so not across them)
    ps, sd, fd = times["plant_step"], times["slave_do_step"], times["fmpy_do_step"]
    inside = {"dynamics (M, V, g, F)": times["dynamics"] / ps,
              "drive solve (active set)": times["drive_solve"] / ps,
              "integrator, end stops": (ps - times["dynamics"] - times["drive_solve"] - times["pose"]) / ps,
              "pose output (forward kinematics)": times["pose"] / ps}
    glue = (sd - ps) / (fd - ps)
    est = {k: f * core_us for k, f in inside.items()}
    est["FMI: slave glue (input checks, outputs)"] = glue * fmi_us
    est[f"FMI: master + pythonfmu ({len(conns)} get/set calls)"] = (1 - glue) * fmi_us
    out = {"profiler": profiler, "steps": n, "plant_fmu_cpu_us_per_step": fmu_us,
           "plant_core_cpu_us_per_step": core_us, "fmi_overhead_cpu_us_per_step": fmi_us,
           "per_step_us": est, "share": {k: v / fmu_us for k, v in est.items()},
           "profiled_share_of_plant_fmu": {k: v / fd for k, v in times.items()}, "profiled_s": times}
    _print(f"\n== (2) the plant FMU's per-step cost: {n} install steps through fmpy's do_step, CPU time "
           f"{fmu_us:.1f} us/step; the core's Plant.step alone {core_us:.1f} us, so FMI {fmi_us:.1f} us; "
           f"split inside each by {profiler} ==")
    for k, v in est.items():
        _print(f"{k:46s}{v:7.1f} us{v / fmu_us:7.1%}")
    return out


# -- (3) scaling with simulated time ------------------------------------------------------

def section_scaling(ssps: dict[str, Path], times_s: tuple[float, ...]) -> dict[str, Any]:
    """Wall and CPU time of a, b and c against simulated time (install, then holding the pose)."""
    rows = []
    _print("\n== (3) cost against simulated time (install, then hold; 1 ms); wall [s] (CPU [s]) ==")
    _print(f"{'simulated [s]':>14s}{'a':>16s}{'b':>16s}{'c':>16s}{'a/b wall (CPU)':>17s}"
           f"{'RTF a':>7s}{'RTF b':>7s}{'RTF c':>7s}{'peak RSS [MB]':>15s}")
    for T in times_s:
        reps = 3 if T <= 60 else 1
        row: dict[str, float] = {"simulated_s": T}
        for k, fn in (("a", lambda: run_ssp(ssps["a"], stop_time=T)), ("b", lambda: run_ssp(ssps["b"], stop_time=T)),
                      ("c", lambda: run_core(stop_time=T))):
            res = [fn()[:2] for _ in range(reps)]
            row[f"{k}_wall_s"] = median(r[0] for r in res)
            row[f"{k}_cpu_s"] = median(r[1] for r in res)
        row["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        rows.append(row)
        cells = "".join(f"{row[f'{k}_wall_s']:9.2f} ({row[f'{k}_cpu_s']:5.1f})" for k in "abc")
        _print(f"{T:14g}{cells}{row['a_wall_s'] / row['b_wall_s']:9.3f} ({row['a_cpu_s'] / row['b_cpu_s']:5.3f})"
               + "".join(f"{T / row[f'{k}_wall_s']:7.2f}" for k in "abc") + f"{row['peak_rss_mb']:15.0f}")
    out: dict[str, Any] = {"rows": rows}
    t = np.array([r["simulated_s"] for r in rows])
    for k in ("a", "b", "c"):
        for clock in ("wall", "cpu"):
            w = np.array([r[f"{k}_{clock}_s"] for r in rows])
            slope, icpt = np.polyfit(t, w, 1)
            seg = [float((w[i + 1] - w[i]) / (t[i + 1] - t[i])) for i in range(len(t) - 1)]
            per = (w / t).tolist()
            out[f"{k}_{clock}"] = {"slope_s_per_simulated_s": float(slope), "intercept_s": float(icpt),
                                   "segment_slopes": seg, "per_simulated_s": per,
                                   "longest_over_shortest_per_simulated_s": per[-1] / per[0]}
            _print(f"{k} {clock:>4s}: {icpt:6.3f} s + {slope * 1e3:6.1f} ms per simulated s (least squares); "
                   f"segment slopes {', '.join(f'{x * 1e3:.1f}' for x in seg)} ms/s; per simulated s at "
                   f"{', '.join(f'{T:g}' for T in t)} s: {', '.join(f'{x * 1e3:.1f}' for x in per)} ms")
    return out


# -- (4) communication step -------------------------------------------------------------

def _h_int(h: float) -> float:
    return min(h, H_INT_CAP)


def section_steps(ssps: dict[str, Path], repeats: int, plot: Path) -> dict[str, Any]:
    """Cost and path error at each communication step; where the Jacobi delay hurts."""
    strategies = list(STRATEGY_IDS)
    cost = []
    T = scenarios.get("install").stop_time
    for h in STEPS:
        a = [run_ssp(ssps["a"], step=h, h_int=_h_int(h))[:2] for _ in range(repeats)]
        setup = run_ssp(ssps["a"], step=h, stop_time=h, h_int=_h_int(h))[:2]
        c = [run_core(step=h, h_int=_h_int(h))[:2] for _ in range(repeats)]
        aw, ac = median(r[0] for r in a), median(r[1] for r in a)
        cost.append({"step_s": h, "h_int_s": _h_int(h), "a_wall_s": aw, "a_cpu_s": ac,
                     "c_wall_s": median(r[0] for r in c), "c_cpu_s": median(r[1] for r in c),
                     "a_cpu_per_simulated_s": (ac - setup[1]) / T, "rtf_a_wall": T / aw, "rtf_a_cpu": T / ac,
                     "rtf_c_cpu": T / median(r[1] for r in c)})
    acc = []
    for sc_name in ("lift", "slide", "move", "install"):
        for st in strategies:
            for h in STEPS:
                run = run_fmpy(ssps["a"], sc_name, st, step=h, check=False, h_int=_h_int(h))
                s = run.summary
                acc.append({"scenario": sc_name, "strategy": st, "step_s": h,
                            "max_path_error_mm": s["max_path_error_mm"],
                            "max_angle_error_mrad": s["max_angle_error_mrad"],
                            "leader_switches": s["leader_switches"],
                            "time_at_limit_s": sum(s[f"time_at_limit_{i}_s"] for i in (1, 2, 3)),
                            "targets_hit": s.get("targets_hit")})
    _print(f"\n== (4) communication step (plant internal step min(h, {H_INT_CAP * 1e3:g} ms)) ==")
    _print(f"{'step [ms]':>10s}{'a wall [s]':>11s}{'a CPU [s]':>10s}{'RTF a (CPU)':>12s}"
           f"{'a CPU per sim. s':>17s}{'c CPU [s]':>10s}{'RTF c':>7s}")
    for r in cost:
        _print(f"{r['step_s'] * 1e3:10g}{r['a_wall_s']:11.2f}{r['a_cpu_s']:10.2f}{r['rtf_a_cpu']:12.2f}"
               f"{r['a_cpu_per_simulated_s']:17.3f}{r['c_cpu_s']:10.3f}{r['rtf_c_cpu']:7.1f}")
    _print(f"{'scenario':>9s}{'strategy':>10s}" + "".join(f"{h * 1e3:>9g} ms" for h in STEPS)
           + "   (max path error [mm]; switches)")
    for sc_name in ("lift", "slide", "move", "install"):
        for st in strategies:
            rs = [r for r in acc if r["scenario"] == sc_name and r["strategy"] == st]
            _print(f"{sc_name:>9s}{st:>10s}" + "".join(f"{r['max_path_error_mm']:9.2f}/{r['leader_switches']:<3d}"
                                                    for r in rs))
    fine = []
    for sc_name in ("lift", "slide"):
        for st in strategies:
            for h in FINE_STEPS:
                s = summary(wallmo.simulate(sc_name, st, step=h, h_int=_h_int(h)))
                fine.append({"scenario": sc_name, "strategy": st, "step_s": h,
                             "max_path_error_mm": s["max_path_error_mm"],
                             "leader_switches": s["leader_switches"]})
    _print("core, finer steps (max path error [mm]):")
    _print(f"{'scenario':>9s}{'strategy':>10s}" + "".join(f"{h * 1e3:>8g}" for h in FINE_STEPS))
    for sc_name in ("lift", "slide"):
        for st in strategies:
            rs = [r for r in fine if r["scenario"] == sc_name and r["strategy"] == st]
            _print(f"{sc_name:>9s}{st:>10s}" + "".join(f"{r['max_path_error_mm']:8.2f}" for r in rs))
    plot_tradeoff(cost, acc, plot)
    _print(f"wrote {plot}")
    return {"cost": cost, "accuracy": acc, "fine": fine}


def plot_tradeoff(cost: list[dict], acc: list[dict], path: Path) -> Path:
    """Path error against cost per simulated second, one line per scenario and strategy."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    per_s = {r["step_s"]: r["a_cpu_per_simulated_s"] for r in cost}
    fig, axes = plt.subplots(1, 4, figsize=(17, 4.2))
    for ax, sc_name in zip(axes, ("lift", "slide", "move", "install")):
        for k, st in enumerate(dict.fromkeys(r["strategy"] for r in acc)):
            rs = sorted((r for r in acc if r["scenario"] == sc_name and r["strategy"] == st),
                        key=lambda r: r["step_s"])
            x = [per_s[r["step_s"]] for r in rs]
            y = [r["max_path_error_mm"] for r in rs]
            ax.plot(x, y, "o-", color=f"C{k}", label=st)
            for r, xi, yi in zip(rs, x, y):
                ax.annotate(f"{r['step_s'] * 1e3:g} ms", (xi, yi), fontsize=7,
                            textcoords="offset points", xytext=(3, 3))
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("CPU time per simulated s under fmpy [s]")
        ax.set_title(sc_name)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("max path error [mm]")
    axes[0].legend()
    fig.suptitle("Accuracy against cost: communication step 0.5-5 ms "
                 f"(plant internal step min(h, {H_INT_CAP * 1e3:g} ms))")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


# -- (5) sweep speed-up -------------------------------------------------------------------

#: The sweep's configurations timed: (set-up, worker processes).  "legacy" is the per-case
#: set-up runs had before (the profile embedded at every case, the SSP unpacked at every case).
SWEEP_CONFIGS = (("legacy", 2), ("worker", 2), ("worker", 1))


def case_overhead(ssp: Path, cases, setup: str, repeats: int = 3) -> dict[str, float]:
    """Median wall and CPU time [s] of ``cases`` run in this process for one step each, as a
    sweep's worker runs them (after a warm-up): everything a case costs but its other steps."""
    from wallmo.system.masters.run import run_fmpy

    walls, cpus = [], []
    for k in range(repeats + 1):
        for c in cases:
            t0, c0 = time.perf_counter(), time.process_time()
            run_fmpy(ssp, c.scenario, c.strategy, step=c.step, stop_time=c.step, check=False,
                     payload=c.payload, setup=setup)
            if k:
                walls.append(time.perf_counter() - t0)
                cpus.append(time.process_time() - c0)
    return {"wall": median(walls), "cpu": median(cpus)}


def section_sweep(ssp: Path, n_cases: int, rounds: int, out_dir: Path) -> dict[str, Any]:
    """``n_cases`` seeded cases: the old per-case set-up against the new on 2 workers, and the new
    on 1 worker (the speed-up), ``rounds`` times, alternating; the per-case overhead."""
    from wallmo.system.studies import sweep
    from wallmo.system.masters.run import clear_worker_cache

    cases = sweep.sample(n_cases, ["lift", "slide", "move"], list(STRATEGY_IDS), [1e-3, 0.5e-3], seed=0)
    overhead = {setup: case_overhead(ssp, cases[:6], setup) for setup in ("legacy", "worker")}
    clear_worker_cache()
    walls: dict[str, list[float]] = {f"{s}_{w}": [] for s, w in SWEEP_CONFIGS}
    ceilings = []
    results: dict[str, list] = {}
    for _ in range(rounds):
        ceilings.append(parallel_ceiling())
        for setup, workers in SWEEP_CONFIGS:
            client = sweep.local_client(workers)
            try:
                client.wait_for_workers(workers)
                sweep.run_sweep(cases[:2 * workers], ssp, client, progress=False, setup=setup)   # warm-up
                t0 = time.perf_counter()
                rows = sweep.run_sweep(cases, ssp, client, progress=False, setup=setup)
                walls[f"{setup}_{workers}"].append(time.perf_counter() - t0)
            finally:
                sweep.close_client(client)
            results[f"{setup}_{workers}"] = rows

    def outcome(r: dict) -> dict:
        return {k: v for k, v in r.items() if k not in ("wall_s", "worker")}

    base = [outcome(r) for r in results["legacy_2"]]
    same = all([outcome(r) for r in rows] == base for rows in results.values())
    ok = sum(r["status"] == "ok" for r in results["worker_2"])
    sweep.write_table(results["worker_2"], out_dir / "sweep64.csv")
    sweep.plot_summary(results["worker_2"], out_dir / "sweep64.png", "bench.perf sweep, 2 workers")
    med = {k: median(v) for k, v in walls.items()}
    case_s = {k: sum(r["wall_s"] for r in rows) / len(rows) for k, rows in results.items()}
    out = {"cases": n_cases, "ok": ok, "rounds": rounds, "wall_s": walls, "median_s": med,
           "before_over_after": med["legacy_2"] / med["worker_2"],
           "speedup_1_to_2_workers": med["worker_1"] / med["worker_2"],
           "case_overhead_s": overhead, "mean_case_wall_s": case_s,
           "machine_ceiling": ceilings, "identical_results": same,
           "load_average_after": os.getloadavg()}
    _print(f"\n== (5) sweep: {n_cases} cases (lift/slide/move x strategies x 0.5/1 ms, payload 40-130 kg), "
           f"{rounds} rounds ==")
    _print(f"2 workers: before (per-case set-up) {med['legacy_2']:.2f} s, after {med['worker_2']:.2f} s: "
           f"{out['before_over_after']:.2f}x; 1 worker after: {med['worker_1']:.2f} s, speed-up 1 -> 2 "
           f"workers {out['speedup_1_to_2_workers']:.2f}")
    _print(f"rounds [s]: " + "; ".join(f"{k} {', '.join(f'{x:.2f}' for x in v)}" for k, v in walls.items()))
    _print(f"per-case overhead (a case run for one step, in-process, median wall / CPU): before "
           f"{overhead['legacy']['wall'] * 1e3:.1f} / {overhead['legacy']['cpu'] * 1e3:.1f} ms, after "
           f"{overhead['worker']['wall'] * 1e3:.1f} / {overhead['worker']['cpu'] * 1e3:.1f} ms; mean case "
           f"wall time before {case_s['legacy_2'] * 1e3:.0f} ms, after {case_s['worker_2'] * 1e3:.0f} ms")
    _print(f"what this machine gave two CPU-bound processes before each round: "
           f"{', '.join(f'{x:.2f}' for x in ceilings)}; {ok} ok; the same rows in every configuration: {same}")
    return out


def _spin(n: int) -> float:
    t0 = time.perf_counter()
    x = 0
    for i in range(n):
        x += i & 7
    return time.perf_counter() - t0


def parallel_ceiling(n: int = 10_000_000) -> float:
    """Throughput of two CPU-bound Python processes over one, right now (2.0 on two idle cores;
    less while other jobs hold the CPUs)."""
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(2) as pool:
        list(pool.map(_spin, [1000, 1000]))          # both processes started
        t0 = time.perf_counter()
        pool.submit(_spin, n).result()
        one = time.perf_counter() - t0
        t0 = time.perf_counter()
        list(pool.map(_spin, [n, n]))
        two = time.perf_counter() - t0
    return 2 * one / two


# -- report -------------------------------------------------------------------------------

class _Tee:
    """stdout also written to a file (the section tables of a run)."""

    def __init__(self, stream, path: Path):
        self.stream, self.file = stream, open(path, "w")

    def write(self, text: str) -> int:
        self.file.write(text)
        return self.stream.write(text)

    def flush(self) -> None:
        self.file.flush()
        self.stream.flush()


def machine() -> dict[str, Any]:
    import fmpy
    import pythonfmu

    return {"python": platform.python_version(), "cpus": os.cpu_count(), "platform": platform.platform(),
            "fmpy": fmpy.__version__, "pythonfmu": pythonfmu.__version__, "numpy": np.__version__,
            "load_average_at_start": os.getloadavg()}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", nargs="+", choices=("floor", "profile", "scaling", "steps", "sweep"),
                    help="run only these sections (default: all)")
    ap.add_argument("--repeats", type=int, default=5, help="runs per median (default 5, at least 5 for a/b)")
    ap.add_argument("--quick", action="store_true", help="smoke run: 3 repeats, 1/10 of the scaling times, "
                                                         "16 sweep cases")
    ap.add_argument("--sweep-rounds", type=int, default=2, help="rounds of the sweep's configurations "
                                                                "(default 2)")
    ap.add_argument("--out", default=str(RESULTS), help=f"results folder (default {RESULTS.relative_to(ROOT)})")
    args = ap.parse_args(argv)
    sections = args.only or ["floor", "profile", "scaling", "steps", "sweep"]
    repeats = 3 if args.quick else args.repeats
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    build = ROOT / "build"
    real = fmu_build.build_all(build, sync_sources=False)["ssp"]
    noop = build_noop_ssp(real, build / "noop")
    tmp = Path(tempfile.mkdtemp(prefix="wallmo_bench_"))
    ssps = {"a": real, "b": noop, "a_trim": trim_ssp(real, tmp / "WallMo_trim.ssp"),
            "b_trim": trim_ssp(noop, tmp / "WallMoNoop_trim.ssp")}
    report: dict[str, Any] = {"machine": machine(), "quick": args.quick}
    stem = "perf_quick" if args.quick else "perf"
    json_path = out_dir / f"{stem}.json"
    sys.stdout = _Tee(sys.stdout, out_dir / f"{stem}{'_' + '_'.join(args.only) if args.only else ''}.txt")
    if json_path.is_file() and args.only:
        report = {**json.loads(json_path.read_text()), **report}
    _print(f"bench.perf: {', '.join(sections)}; python {report['machine']['python']}, "
           f"{report['machine']['cpus']} CPUs, load {report['machine']['load_average_at_start'][0]:.2f}")
    if "floor" in sections:
        report["floor"] = section_floor(ssps, repeats)
    if "profile" in sections:
        report["profile"] = section_profile(real, repeats)
    if "scaling" in sections:
        times_s = tuple(t / 10 for t in SCALING_TIMES) if args.quick else SCALING_TIMES
        report["scaling"] = section_scaling(ssps, times_s)
    if "steps" in sections:
        report["steps"] = section_steps(ssps, 1 if args.quick else 3, out_dir / "step_tradeoff.png")
    if "sweep" in sections:
        report["sweep"] = section_sweep(real, 16 if args.quick else 64, 1 if args.quick else args.sweep_rounds,
                                        out_dir)
    json_path.write_text(json.dumps(report, indent=1, default=float) + "\n")
    _print(f"\nwrote {json_path}")
    return 0


if __name__ == "__main__":
    status = main()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(status)      # pythonfmu 0.7.0 can corrupt the heap at interpreter teardown (PythonFMU #228)
