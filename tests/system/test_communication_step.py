"""Every communication step a master may choose: the SSP at 0.25-2 ms and at steps that vary.

The SSD binds the plant's h_int = 1 ms (as do the FMU's defaults): 0.25, 0.5 and 0.75 ms are one
RK4 substep of their own length, 2 ms two of 1 ms.  The error of fmpy's Jacobi coupling (each
component sees the others' outputs of the previous communication point) is first order in h,
and so is what is measured here.  Results are compared at the points common to every step,
multiples of 6 ms.
"""
from __future__ import annotations

import math
import shutil

import numpy as np
import pytest
from fmpy import extract
from fmpy.ssp.simulation import add_path, free_fmu, instantiate_fmu, simulate_ssp
from fmpy.ssp.ssd import find_components, find_connectors, get_connections, read_ssd

from wallmo.operation import scenarios
from wallmo.analysis import summary
from wallmo.system.studies.cases import varying_steps
from wallmo.system.masters.resolved_scenario import resolve
from wallmo.system.masters.run import align_fmpy
from wallmo.system.ssp.format import fmpy_parameter_set

STEPS = (0.25e-3, 0.5e-3, 0.75e-3, 1e-3, 2e-3)
COMMON = 6e-3            #: every step of STEPS divides it
COMPARED = ("q1", "q2", "q3", "x", "y", "theta")


class BatchedStep:
    """fmpy.ssp.simulation.do_step for one component with the inputs set and the outputs read
    one call per type instead of one per variable (fmpy's per-variable calls took half of a run's
    time).  The same conversions as fmpy's set_value/get_value, so the same values: the master
    below is fmpy's bit for bit (test_master_with_steps_from_a_list_is_fmpys_master,
    test_install_runs_are_fmpys_simulate_ssp_long)."""

    def __init__(self, component):
        self.fmu = component.fmu
        self.ins: dict[str, tuple[list, list]] = {}
        self.outs: dict[str, tuple[list, list]] = {}
        for c in component.connectors:
            v = component.variables[c.name]
            kind = "Integer" if v.type == "Enumeration" else v.type
            if kind not in ("Real", "Integer", "Boolean"):
                raise TypeError(f"unsupported type {v.type} of {c.name}")
            vrs, cons = (self.ins if c.kind == "input" else self.outs).setdefault(kind, ([], []))
            vrs.append(v.valueReference)
            cons.append(c)

    def __call__(self, time: float, h: float) -> None:
        f = self.fmu
        for kind, (vrs, cons) in self.ins.items():
            if kind == "Real":
                f.setReal(vrs, [float(c.value) for c in cons])
            elif kind == "Integer":
                f.setInteger(vrs, [int(c.value) for c in cons])
            else:
                f.setBoolean(vrs, [c.value != 0.0 for c in cons])
        f.doStep(currentCommunicationPoint=time, communicationStepSize=h)
        for kind, (vrs, cons) in self.outs.items():
            values = (f.getReal(vrs) if kind == "Real" else f.getInteger(vrs) if kind == "Integer"
                      else [b != 0 for b in f.getBoolean(vrs)])
            for c, value in zip(cons, values):
                c.value = value


def simulate_ssp_steps(ssp, steps, parameter_set=None) -> np.ndarray:
    """fmpy's simulate_ssp (Jacobi: every component steps on the outputs of the last
    communication point; every connector 0.0 before the first), with the communication step
    of each call taken from ``steps`` [s].  Built from fmpy's own pieces; row k holds the
    values after step k (fmpy's simulate_ssp labels that row with the step's start time)."""
    ssd = read_ssd(str(ssp))
    assert all(c.parent is ssd.system for c in find_components(ssd.system)), "a flat system only"
    add_path(ssd.system)
    components, connectors = find_components(ssd.system), find_connectors(ssd.system)
    connections = get_connections(ssd.system)
    unzipdir = extract(str(ssp))
    try:
        for connector in connectors:
            connector.value = 0.0
        for component in components:
            instantiate_fmu(component, unzipdir, 0.0, None, parameter_set)
        stepping = [BatchedStep(component) for component in components]
        time, rows = 0.0, []
        for h in steps:
            for step in stepping:
                step(time, h)
            for start, end in connections:
                end.value = start.value
            rows.append((time, *(c.value for c in connectors)))
            time += h
        for component in components:
            free_fmu(component)
    finally:
        shutil.rmtree(unzipdir, ignore_errors=True)
    kinds = {bool: np.bool_, int: np.int32, float: np.float64}
    dtype = [("time", np.float64)] + [(c.path, kinds[type(v)]) for c, v in zip(connectors, rows[0][1:])]
    return np.array(rows, dtype=dtype)


def fixed_step_run(ssp, h: float, stop_time: float, values: dict | None = None) -> np.ndarray:
    """fmpy's simulate_ssp at step h, exactly round(stop_time / h) steps, as a wallmo result
    (row k at (k + 1) h); ``values`` a typed parameter set, None the FMUs' defaults."""
    n = round(stop_time / h)
    ps = None if values is None else fmpy_parameter_set(values)
    return align_fmpy(simulate_ssp(str(ssp), stop_time=(n - 0.5) * h, step_size=h, parameter_set=ps), h)


def fixed_step_steps(ssp, h: float, stop_time: float) -> np.ndarray:
    """fixed_step_run (FMU defaults) through simulate_ssp_steps: the same result bit for bit
    (test_install_runs_are_fmpys_simulate_ssp_long), in about half the time."""
    return align_fmpy(simulate_ssp_steps(ssp, [h] * round(stop_time / h)), h)


def at_common_points(data: np.ndarray, h: float) -> np.ndarray:
    """The rows of a fixed-step result at the multiples of COMMON."""
    k = round(COMMON / h)
    return data[k - 1::k]


def distance(values: np.ndarray, times: np.ndarray, ref: np.ndarray, f: str) -> float:
    """max |values - ref[f]| at ``times``, ref (a fine fixed-step result) interpolated linearly."""
    return float(np.abs(values - np.interp(times, ref["time"], ref[f])).max())


@pytest.fixture(scope="module")
def install_runs(built):
    """The bare SSP (FMU defaults: install, nominal, h_int 1 ms) at every step of STEPS, fmpy's
    master stepped by the test's (fixed_step_steps)."""
    return {h: fixed_step_steps(built["ssp"], h, 5.802) for h in STEPS}


def orders(runs: dict, f: str) -> tuple[list[float], list[float]]:
    """(|y(2h) - y(h)| for h = 1, 0.5, 0.25 ms, the two observed orders log2 of their ratios)."""
    c = {h: at_common_points(r, h)[f] for h, r in runs.items()}
    diffs = [float(np.abs(c[2 * h] - c[h]).max()) for h in (1e-3, 0.5e-3, 0.25e-3)]
    return diffs, [math.log2(diffs[i] / diffs[i + 1]) for i in range(2)]


def test_master_with_steps_from_a_list_is_fmpys_master(built):
    """At a constant step the test's master gives fmpy's simulate_ssp bit for bit (0.1 s of a
    Lift here; the install runs of every step in STEPS: test_install_runs_are_fmpys_simulate_ssp_long)."""
    values = resolve("lift", "paper", {}).values
    ref = simulate_ssp(str(built["ssp"]), stop_time=0.0995, step_size=1e-3,
                       parameter_set=fmpy_parameter_set(values))
    own = simulate_ssp_steps(built["ssp"], [1e-3] * 100, fmpy_parameter_set(values))
    assert len(own) == len(ref) == 100
    for name in ref.dtype.names:
        assert np.array_equal(own[name], ref[name]), name


def test_bare_ssp_runs_at_every_step_and_converges_first_order(install_runs):
    """Install (no drive saturates): orders 0.999-1.009 measured for every joint and the pose;
    0.75 ms, which does not divide 1 ms, lies where order 1 puts it: |y(0.75) - y(0.25)| /
    |y(1) - y(0.25)| = (0.75 - 0.25) / (1 - 0.25) = 2/3 (measured 0.6658-0.6669)."""
    fine = at_common_points(install_runs[0.25e-3], 0.25e-3)
    for h, run in install_runs.items():
        assert len(run) == round(5.802 / h) and run["time"][-1] == pytest.approx(5.802)
    for f in COMPARED:
        diffs, p = orders(install_runs, f)
        e = {h: float(np.abs(at_common_points(install_runs[h], h)[f] - fine[f]).max()) for h in (0.75e-3, 1e-3)}
        print(f"install {f}: |y(2h) - y(h)| = {['%.3g' % d for d in diffs]}, orders {['%.3f' % v for v in p]}, "
              f"E(0.75)/E(1) = {e[0.75e-3] / e[1e-3]:.4f}")
        assert all(0.95 <= v <= 1.05 for v in p), (f, p)
        assert e[0.75e-3] / e[1e-3] == pytest.approx(2 / 3, abs=0.01), f
    assert max(orders(install_runs, "y")[0]) < 0.1e-3      # 2 ms against 1 ms: 0.05 mm on the tool


@pytest.mark.long
def test_install_runs_are_fmpys_simulate_ssp_long(built, install_runs):
    """The install runs at every step of STEPS, made by the test's master, are fmpy's
    simulate_ssp's bit for bit (the default test_master_with_steps_from_a_list_is_fmpys_master
    checks 0.1 s of a Lift)."""
    for h, run in install_runs.items():
        ref = fixed_step_run(built["ssp"], h, 5.802)
        assert run.dtype == ref.dtype and len(run) == len(ref), h
        for name in ref.dtype.names:
            assert np.array_equal(run[name], ref[name]), (h, name)


def test_saturated_lift_converges_in_the_step(built):
    """Lift at the paper's 3 m/s, nominal: joint 1 at its limit most of the run, the guard brakes.
    Measured orders (halving 2 -> 1 -> 0.5 -> 0.25 ms): q2 1.02 / 1.01, q3 1.22 / 0.99, q1 1.12 /
    1.03; x, y, theta at least 0.75.  q3 converges faster than first order from 2 to 1 ms
    (1.01 without the exchange-delay compensation): the compensation removes the first-order
    part of the panel angle's lag, the Jacobi coupling's order 1 stays."""
    values = resolve("lift", "nominal", {}).values
    runs = {h: fixed_step_run(built["ssp"], h, 0.25, values) for h in (0.25e-3, 0.5e-3, 1e-3, 2e-3)}
    for f in COMPARED:
        diffs, p = orders(runs, f)
        print(f"lift nominal {f}: |y(2h) - y(h)| = {['%.3g' % d for d in diffs]}, orders {['%.3f' % v for v in p]}")
        assert all(v >= 0.75 for v in p), (f, p)
        if f in ("y", "q2", "q3"):
            assert all(0.95 <= v <= 1.25 for v in p), (f, p)


def test_install_at_random_steps_is_within_the_fixed_step_runs(built, install_runs):
    """Steps drawn in [0.25, 2] ms (mean 1.12 ms): the run lies farther from the 0.25 ms run
    than the 1 ms run does and nearer than the 2 ms run, as a fixed step of 1.18-1.21 ms would
    (seed 17; 1.15-1.2 ms before the exchange-delay compensation, over 5 seeds 1.08-1.25 ms); from
    the 1 ms run it is 15 um on y, 35 urad on q1."""
    steps = varying_steps(17, 5.802)
    run = simulate_ssp_steps(built["ssp"], steps)
    times = np.cumsum(steps)
    fine, one, two = (install_runs[h] for h in (0.25e-3, 1e-3, 2e-3))
    for f in COMPARED:
        d_fine = distance(run[f"plant.{f}"], times, fine, f)
        d_one = distance(run[f"plant.{f}"], times, one, f)
        e_one = float(np.abs(at_common_points(one, 1e-3)[f] - at_common_points(fine, 0.25e-3)[f]).max())
        e_two = float(np.abs(at_common_points(two, 2e-3)[f] - at_common_points(fine, 0.25e-3)[f]).max())
        h_eq = 0.25e-3 + 0.75e-3 * d_fine / e_one          # E(h) = C (h - 0.25 ms) at order 1
        print(f"install, random steps (mean {steps.mean() * 1e3:.3f} ms) {f}: {d_fine:.3g} from 0.25 ms, "
              f"{d_one:.3g} from 1 ms; fixed 1 ms {e_one:.3g}, 2 ms {e_two:.3g}; as a step of {h_eq * 1e3:.3f} ms")
        assert e_one < d_fine < e_two, f
        assert d_one < 0.3 * e_one, f


def random_step_result(ssp, steps, values: dict) -> np.ndarray:
    """A wallmo result (row k at the end of step k) of the SSP stepped by ``steps``."""
    data = align_fmpy(simulate_ssp_steps(ssp, steps, fmpy_parameter_set(values)), 1.0)
    data["time"] = np.cumsum(steps)
    return data


@pytest.mark.parametrize("scenario", ["lift", "slide", "move"])
def test_saturating_primitives_at_random_steps_are_near_the_2ms_run_nominal(built, scenario):
    """Nominal strategy, drives saturating: the random-step run is at most 1.6 times as far
    from the 0.25 ms run as the fixed 2 ms run, on every joint and the pose (largest ratio over
    10 seeds: lift 0.73-1.52, slide 0.60-0.69, move 0.56-1.22)."""
    values = resolve(scenario, "nominal", {}).values
    fine = fixed_step_run(built["ssp"], 0.25e-3, 0.25, values)
    two = fixed_step_run(built["ssp"], 2e-3, 0.25, values)
    run = random_step_result(built["ssp"], varying_steps(17, 0.25), values)
    for f in COMPARED:
        d = distance(run[f], run["time"], fine, f)
        e_two = distance(two[f], two["time"], fine, f)
        print(f"{scenario} nominal, random steps {f}: {d:.3g} from 0.25 ms; fixed 2 ms {e_two:.3g}")
        assert d <= 1.6 * e_two, f


@pytest.mark.parametrize("strategy", ["nominal", "paper", "robust"])
def test_lift_at_random_steps_runs_with_every_strategy(built, strategy, capfd):
    """No error at any step sequence.  What the varying step does to each strategy (measured,
    seed 17; fixed 0.25 / 1 / 2 ms in brackets; docs/results.md, "Varying communication step"):
    nominal 33.9 mm path error (32.2 / 33.0 / 34.0); robust 0.048 mm (0.062 / 0.018 / 0.029), its
    per-step rate limits meeting steps of other lengths; the paper's law stays near the path
    (2.52 mm; 2.00 / 1.59 / 3.22) but its leader chatters between the joints (34 switches; 2 / 2
    / 2) and the panel goes down 94 mm instead of up 333 mm, so its controller FMU warns, once, at
    the first step that changes; the others do not."""
    values = resolve("lift", strategy, {}).values
    capfd.readouterr()
    run = random_step_result(built["ssp"], varying_steps(17, 0.25), values)
    warnings = [line for line in capfd.readouterr().err.splitlines() if ": warning: " in line]
    s = summary(run, scenarios.get("lift").targets)
    rise = float(run["y"][-1] - run["y"][0])
    print(f"lift {strategy}, random steps: path error {s['max_path_error_mm']:.3g} mm, "
          f"{s['leader_switches']} leader switches, the tool rises {rise * 1e3:.0f} mm")
    assert s["nan_values"] == 0 and np.isfinite(s["max_path_error_mm"])
    if strategy == "paper":
        assert len(warnings) == 1, warnings
        assert warnings[0].startswith("WallMoController 'controller': warning: the paper strategy is made "
                                      "for a fixed communication step, and it changed from 0.00172888 s "
                                      "to 0.000531703 s at t = 0.00172888 s: ")
    else:
        assert warnings == []
        assert rise > 0.2


def test_the_paper_law_at_a_fixed_step_does_not_warn(built, capfd):
    """fmpy's own master at 1 ms: the paper's controller FMU writes no warning."""
    capfd.readouterr()
    fixed_step_run(built["ssp"], 1e-3, 0.05, resolve("lift", "paper", {}).values)
    assert ": warning: " not in capfd.readouterr().err
