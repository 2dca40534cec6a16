"""The saturation study on the SSP under fmpy's master, and docs/results.md made from it.

``wallmo study`` runs every case of :mod:`wallmo.system.studies.cases` with every strategy
on WallMo.ssp at 1 ms, compares the Lift times with the time-optimal bound
(:mod:`wallmo.system.studies.time_optimal`, from the project's own dynamic model), adds a
robustness grid over the payload range (the core's reference simulation,
which agrees with the co-simulation to 1e-9: tests/system/test_saturation.py)
and the install scenario at full stick speed, and writes the tables, the
plots and the text of docs/results.md.
"""
from __future__ import annotations

import csv
import math
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ... import analysis, simulation
from ...control.controller import STRATEGY_IDS
from ...control.limits import BRAKE_SHARE, LOAD_MAX, MARGIN, path_brake, stop_speed
from ...control.payload import payload_interval
from ...control.prediction import JACOBI_DELAY
from ...control.primitives import LIFT
from ...control.strategies.robust import DEMAND_RISE, SHARE_TRUSTED
from ...operation import scenarios
from ...operation.scenarios import LIFT_Q0
from ...robot.drives import HELD, SETPOINT_MODES
from ...robot.dynamics import arm_model
from ...robot.kinematics import forward
from ...robot.params import DEFAULT
from .cases import (BOUND_PAYLOADS, BOUND_SPEED, LIFT_WINDOW, PAYLOADS, SPEEDS, STEP_CASES, STEPS,
                          VARYING_STEP_RANGE, VARYING_STEP_SEEDS, StudyCase, cases, varying_steps)
from ..masters.run import publish_outputs, run_fmpy
from ..presentation.text import table_cell

STRATEGY_NAMES = tuple(STRATEGY_IDS)
#: Goals of the study: largest path error [mm] (goal, stretch), Lift time against the safe
#: time-optimal bound (goal, stretch), leader switches in any one second.
PATH_ERROR_GOAL_MM = scenarios.POSITION_TOLERANCE * 1e3
PATH_ERROR_STRETCH_MM = 0.5
TIME_GOAL = 1.05
TIME_STRETCH = 1.02
SWITCH_GOAL_PER_S = 5
#: Payloads of the robustness grid [kg] and its extra speeds (Slide [rad/s], Move [m/s]).
GRID_PAYLOADS = tuple(float(m) for m in range(40, 131, 5))
GRID_EXTRA = (("slide", 2.0), ("move", 1.0))
#: Install at full stick speed: the study's top speeds, stick ramps short enough to saturate [s].
INSTALL_S_MAX = scenarios.FULL_STICK_S_MAX
INSTALL_RAMPS = (0.25, 0.1, 0.05)
#: docs/results.md's pointer to the mechanisms behind its numbers (measured while the laws were
#: built; the prose is docs/mechanisms.md).
MECHANISMS_POINTER = ("What makes each strategy behave as the tables show, measured while the laws "
                      "were built: [mechanisms.md](mechanisms.md).")


def time_optimal_bounds(payloads, speeds=SPEEDS["lift"]) -> dict[float, dict[str, float]]:
    """{payload: {"free": t*, "safe": t* able to stop inside the joint-limit guard's segment,
    s_max: t* with ds/dt <= s_max}} [s] to y0 + LIFT_DISTANCE."""
    from . import time_optimal as to

    out = {}
    for m in payloads:
        b = {"free": to.lift_time_optimal(m, distance=scenarios.LIFT_DISTANCE, method="integration"),
             "safe": to.safe_lift_time_optimal(m, distance=scenarios.LIFT_DISTANCE, method="integration")}
        for v in speeds:
            b[v] = to.lift_time_optimal(m, distance=scenarios.LIFT_DISTANCE, method="integration", sd_max=v)
        out[float(m)] = b
    return out


def evaluate(case: StudyCase, data: np.ndarray, bounds: dict[str, float] | None) -> dict[str, Any]:
    """One table row: the case, its figures of merit and the goals they meet."""
    s = analysis.summary(data)
    row: dict[str, Any] = {
        "case": case.name, "primitive": case.primitive, "direction": case.direction,
        "s_max": case.s_max, "payload_kg": case.payload,
        "path_error_mm": s["max_path_error_mm"], "angle_error_mrad": s["max_angle_error_mrad"],
        "switches": s["leader_switches"], "switches_per_s": s["max_switches_per_s"],
        "end_stop_s": sum(s[f"end_stop_{i}_s"] for i in (1, 2, 3)),
        "at_limit_s": max(s[f"time_at_limit_{i}_s"] for i in (1, 2, 3)),
        "nan_values": s["nan_values"],
    }
    if case.timed and bounds:
        t = analysis.lift_time(data)
        row["lift_time_s"] = t
        row["time_ratio"] = t / bounds["free"]
        row["time_ratio_capped"] = t / bounds.get(case.s_max, bounds["free"])
        row["time_ratio_safe"] = t / bounds["safe"]
    row["ok"] = bool(row["path_error_mm"] <= PATH_ERROR_GOAL_MM and row["end_stop_s"] == 0
                     and row["nan_values"] == 0 and row["switches_per_s"] <= SWITCH_GOAL_PER_S)
    return row


def run_study(ssp, payloads=PAYLOADS, strategies=STRATEGY_NAMES,
              progress: Callable[[str], None] | None = None):
    """(rows, results, bounds): every case x strategy on the SSP under fmpy at 1 ms.

    results maps (case name, payload, strategy) to the aligned result.
    """
    bounds = time_optimal_bounds(payloads)
    rows, results = [], {}
    for case in cases(payloads):
        b = bounds[case.payload]
        for strategy in strategies:
            run = run_fmpy(ssp, case.primitive, strategy, **case.params(b["free"]))
            row = evaluate(case, run.data, b)
            row["strategy"] = strategy
            rows.append(row)
            results[(case.name, case.payload, strategy)] = run.data
            if progress:
                progress(f"{case.name} {case.payload:g} kg {strategy}: "
                         f"{row['path_error_mm']:.3g} mm")
    return rows, results, bounds


def robustness_grid(payloads=GRID_PAYLOADS, strategy: str = "robust", **params) -> list[dict[str, Any]]:
    """Every case, plus Slide and Move at lower speeds, over the payload grid (core simulation);
    ``params``: further scenario parameters of every case."""
    bounds = time_optimal_bounds(payloads)
    rows = []
    for m in payloads:
        extra = [StudyCase(p, d, v, float(m)) for p, v in GRID_EXTRA for d in (1, -1)]
        for case in cases([m]) + extra:
            data = simulation.simulate_scenario(case.scenario(bounds[float(m)]["free"], **params), strategy)
            rows.append(evaluate(case, data, bounds[float(m)]))
    return rows


def effort_use(data: np.ndarray, payload: float, joint: int = 1) -> dict[str, float]:
    """How much of joint ``joint``'s limit a Lift-up run uses while it accelerates.

    ``sampled``: mean of the efforts the plant reports at the communication
    points (the controller's view).  ``delivered``: mean of the efforts that
    move the arm as it moved, from the inverse dynamics of the measured
    motion (accelerations by central differences) - the mean over each step.
    The difference is the in-step ripple of the drive effort under a held
    speed reference: the sampled value is the step's peak.
    """
    from ...robot.arrays import inverse_dynamics
    from ...robot.params import DEFAULT

    p = DEFAULT.with_payload(payload)
    t = data["time"]
    h = float(t[1] - t[0])
    t03 = analysis.lift_time(data)
    idx = np.nonzero((t > 0.03) & (t < min(t03, t[-2])))[0]
    sampled, delivered = [], []
    for k in idx:
        q = [data[f"q{i}"][k] for i in (1, 2, 3)]
        qd = [data[f"qd{i}"][k] for i in (1, 2, 3)]
        qdd = [(data[f"qd{i}"][k + 1] - data[f"qd{i}"][k - 1]) / (2 * h) for i in (1, 2, 3)]
        sampled.append(abs(data[f"tau{joint}"][k]) / p.tau_max[joint - 1])
        delivered.append(abs(inverse_dynamics(q, qd, qdd, p)[joint - 1]) / p.tau_max[joint - 1])
    return {"sampled": float(np.mean(sampled)), "delivered": float(np.mean(delivered))}


def install_full_speed(ssp, strategies=STRATEGY_NAMES) -> list[dict[str, Any]]:
    """The install scenario at the study's top speeds and short stick ramps, on the SSP."""
    rows = []
    for ramp in INSTALL_RAMPS:
        for strategy in strategies:
            run = run_fmpy(ssp, "install", strategy, s_max=list(INSTALL_S_MAX), ramp=ramp)
            s = run.summary
            rows.append({"ramp_s": ramp, "strategy": strategy,
                         "path_error_mm": s["max_path_error_mm"],
                         "target_miss_mm": s["target_miss_mm"],
                         "final_theta_mrad": s["final_theta_mrad"],
                         "at_limit_s": max(s[f"time_at_limit_{i}_s"] for i in (1, 2, 3)),
                         "targets_hit": s["targets_hit"]})
    return rows


def lift_bound_rows(ssp, rows, payloads=BOUND_PAYLOADS, strategy: str = "robust", **params
                    ) -> list[dict[str, Any]]:
    """Robust's Lift up at BOUND_SPEED per payload against both bounds: the study's row where it
    ran the case, else a run on the SSP; ``params``: further scenario parameters of the runs."""
    bounds = time_optimal_bounds([m for m in payloads if not _by(
        rows, case=StudyCase("lift", 1, BOUND_SPEED, float(m)).name, payload_kg=float(m), strategy=strategy)])
    out = []
    for m in payloads:
        case = StudyCase("lift", 1, BOUND_SPEED, float(m))
        done = _by(rows, case=case.name, payload_kg=case.payload, strategy=strategy)
        if done:
            out.append(done[0])
            continue
        b = bounds[case.payload]
        row = evaluate(case, run_fmpy(ssp, case.primitive, strategy, **case.params(b["free"], **params)).data, b)
        row["strategy"] = strategy
        out.append(row)
    return out


def setpoint_modes(ssp, rows, grid, strategy: str = "robust") -> list[dict[str, Any]]:
    """Per drive setpoint mode (wallmo.robot.drives.SETPOINT_MODES): robust's Lift against the bounds
    (lift_bound_rows), its worst case over the study (SSP) and over the robustness grid (core).
    The held mode is the study's own (``rows``, ``grid``)."""
    out = []
    for mode, cls in SETPOINT_MODES.items():
        if mode == HELD:
            study_rows = _by(rows, strategy=strategy)
            grid_rows = grid
            lift = lift_bound_rows(ssp, rows, strategy=strategy)
        else:
            bounds = time_optimal_bounds(PAYLOADS)
            study_rows = [evaluate(c, run_fmpy(ssp, c.primitive, strategy, **c.params(
                bounds[c.payload]["free"], setpoint_mode=mode)).data, bounds[c.payload]) for c in cases()]
            grid_rows = robustness_grid(strategy=strategy, setpoint_mode=mode)
            lift = lift_bound_rows(ssp, [], strategy=strategy, setpoint_mode=mode)
        out.append({"mode": mode, "name": cls.name, "lift": lift, "study": study_rows, "grid": grid_rows})
    return out


def operator_install(ssp, payloads=PAYLOADS, strategies=STRATEGY_NAMES):
    """(rows, results): the ``operator`` scenario (full stick speeds, an operator in the loop)
    per payload and strategy on the SSP; results maps (payload, strategy) to the result."""
    rows, results = [], {}
    for m in payloads:
        for strategy in strategies:
            run = run_fmpy(ssp, "operator", strategy, payload=float(m))
            s = run.summary
            rows.append({"payload_kg": float(m), "strategy": strategy, "seated_s": s["seated_s"],
                         "target_miss_mm": s["target_miss_mm"],
                         "final_theta_mrad": s["final_theta_mrad"],
                         "path_error_mm": s["max_path_error_mm"],
                         "end_stop_s": sum(s[f"end_stop_{i}_s"] for i in (1, 2, 3)),
                         "switches_per_s": s["max_switches_per_s"],
                         "targets_hit": s["targets_hit"], "stop_time_s": run.stop_time})
            results[(float(m), strategy)] = run.data
    return rows, results


def write_operator_plots(results, out: Path) -> list[Path]:
    """One figure per payload: the stick, the panel and the targets over time, every strategy."""
    from ..presentation.plots import plot_operator

    targets = scenarios.get("operator").targets
    written = []
    for m in sorted({m for m, _ in results}):
        runs = {s: results[(m, s)] for s in STRATEGY_NAMES if (m, s) in results}
        path = out / f"operator_{m:g}kg.png"
        written.append(Path(plot_operator(runs, targets, str(path), f"operator in the loop at {m:g} kg")))
    return written


def lift_scenario(ssp, strategies=STRATEGY_NAMES) -> list[dict[str, Any]]:
    """The ``lift`` scenario as ``wallmo compare lift`` runs it (the paper's stick), on the SSP."""
    rows = []
    for strategy in strategies:
        run = run_fmpy(ssp, "lift", strategy)
        rows.append({"strategy": strategy, "path_error_mm": run.summary["max_path_error_mm"],
                     "lift_time_s": analysis.lift_time(run.data),
                     "stop_time_s": run.stop_time})
    return rows


def step_table(strategies=STRATEGY_NAMES) -> list[dict[str, Any]]:
    """Max path error [mm] of each STEP_CASES case per communication step, without (the law on
    the measurements) and with the exchange-delay compensation; the core simulation (the SSP's
    FMUs have no switch to turn the compensation off)."""
    rows = []
    for name, params in STEP_CASES.items():
        for strategy in strategies:
            for delay in (None, JACOBI_DELAY):
                row: dict[str, Any] = {"case": name, "strategy": strategy, "compensated": delay is not None}
                for h in STEPS:
                    # the plant's internal step stays the SSD's 1 ms (scenarios.STEP)
                    sc = scenarios.get("lift", step=h, h_int=scenarios.STEP, **params)
                    data = simulation.simulate_scenario(sc, strategy, delay=delay)
                    row[h] = analysis.summary(data)["max_path_error_mm"]
                rows.append(row)
    return rows


def varying_step_table(strategies=STRATEGY_NAMES) -> list[dict[str, Any]]:
    """The `lift` scenario per strategy at fixed steps (the ends of VARYING_STEP_RANGE and 1 ms)
    and at steps drawn in VARYING_STEP_RANGE, one run per seed of VARYING_STEP_SEEDS; the core
    simulation with the SSD's 1 ms internal step (it gives the SSP run's numbers)."""
    lo, hi = VARYING_STEP_RANGE
    rows = []
    for strategy in strategies:
        runs = [(f"fixed {h * 1e3:g} ms", scenarios.get("lift", step=h, h_int=scenarios.STEP), None)
                for h in (lo, scenarios.STEP, hi)]
        sc = scenarios.get("lift")
        runs += [(f"varying, seed {seed}", sc, varying_steps(seed, sc.stop_time)) for seed in VARYING_STEP_SEEDS]
        for label, sc_run, steps in runs:
            data = simulation.simulate_scenario(sc_run, strategy, steps=steps)
            s = analysis.summary(data)
            rows.append({"strategy": strategy, "steps": label, "path_error_mm": s["max_path_error_mm"],
                         "switches": s["leader_switches"], "rise_mm": float(data["y"][-1] - data["y"][0]) * 1e3,
                         "at_limit_rows": [int(np.count_nonzero(data[f"sat{i}"])) for i in (1, 2, 3)]})
    return rows


def _varying_step_section(rows: list[dict[str, Any]]) -> list[str]:
    """docs/results.md's table of the `lift` scenario at a varying communication step."""
    lo, hi = VARYING_STEP_RANGE
    sc = scenarios.get("lift")
    return [
        "## Varying communication step",
        "",
        f"The `lift` scenario ({sc.stop_time:g} s, the stick ramped to {sc.s_max[2]:g} m/s) at fixed steps and at "
        f"steps drawn uniformly in [{lo * 1e3:g}, {hi * 1e3:g}] ms, as a master that varies its step takes "
        "them (the FMUs take any step; `wallmo`'s own masters keep it fixed); the core simulation, which gives "
        "the SSP run's numbers (seed 17: `tests/system/test_communication_step.py`). `rise` is how far the panel "
        "goes up; `rows at limit` counts the samples at which each drive is at its effort limit. The "
        "drives spread a reference's change over the step that follows, whatever its length, so a short "
        "step after a long one kicks the drives of joints that only follow the path into their limits. "
        "The paper's eq. 6 then hands the lead to them, each new leader is commanded the stick's speed, "
        "and the lead chatters until the path runs backwards: the panel goes down. Nominal and robust "
        "do not take their path from a saturated joint and go up. The paper's law is kept as the paper "
        "gives it (docs/mechanisms.md, \"paper: a varying step\", has what was tried on its sampling); the "
        "controller warns once, at the first step whose length differs from the one before, when it "
        "runs the paper's law (the FMU logs it with status fmi2Warning and writes it to stderr), and "
        "the numbers are as before the warning.",
        "",
        _table(["strategy", "steps", "path error [mm]", "leader switches", "rise [mm]",
                "rows at limit (joints 1, 2, 3)"],
               [[r["strategy"], r["steps"], r["path_error_mm"], r["switches"], r["rise_mm"],
                 ", ".join(str(n) for n in r["at_limit_rows"])] for r in rows]),
    ]


def _step_section(steps: list[dict[str, Any]]) -> list[str]:
    """docs/results.md's table of the path error against the communication step."""
    q0 = STEP_CASES["unsaturated"]["q0"]
    table = [[r["case"], r["strategy"], r["compensated"]] + [r[h] for h in STEPS]
             + [math.log2(r[STEPS[-1]] / r[STEPS[-2]]), r[STEPS[-1]] - r[STEPS[-2]]] for r in steps]
    return [
        "## Communication step: the exchange delay compensated",
        "",
        "Under Jacobi coupling the controller acts on measurements one step old and the plant holds "
        "its output over the step after, so without compensation the arm lags about two steps and the "
        "path error grows in proportion to the step. The controller predicts the joint state for the "
        "middle of that hold and adds each drive's measured lag (`wallmo.control.prediction`, "
        "`docs/core.md`). Max path error [mm] of a Lift up at 3 m/s: *unsaturated* from "
        f"q0 = {q0} at {STEP_CASES['unsaturated']['payload']:g} kg, stick ramped over 0.2 s and held, "
        "0.6 s (no drive at its limit at the samples without compensation); *paper's Lift* the "
        "`lift` scenario (joint 1 saturates). The core simulation (the FMUs cannot turn the "
        "compensation off; the core agrees with the SSP run to 1e-9). `order` is log2 of the "
        "2 ms error over the 1 ms one, `per ms` their difference.",
        "",
        _table(["case", "strategy", "compensated"] + [f"{h * 1e3:g} ms" for h in STEPS]
               + ["order 1-2 ms", "per ms [mm]"], table),
    ]


# ---------------------------------------------------------------------------
# report


def _table(header: list[str], rows: list[list[Any]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(table_cell(v, markdown=True) for v in r) + " |" for r in rows]
    return "\n".join(lines)


def _by(rows, **keys):
    return [r for r in rows if all(r.get(k) == v for k, v in keys.items())]


def write_plots(results, out: Path, payloads=PAYLOADS) -> list[Path]:
    """One side-by-side figure per primitive (stick +) and payload."""
    from ..presentation.plots import plot_compare

    written = []
    for m in payloads:
        for name in (f"{prim}+{SPEEDS[prim][0]:g}" for prim in ("lift", "slide", "move")):
            runs = {s: results[(name, m, s)] for s in STRATEGY_NAMES if (name, m, s) in results}
            path = out / f"{name.replace('+', '_up_').replace('.', '_')}_{m:g}kg.png"
            written.append(Path(plot_compare(runs, str(path), f"{name} at {m:g} kg")))
    return written


def report(rows, results, bounds, grid, install, effort, figures, elapsed: float,
           scenario_lift: list[dict[str, Any]] | None = None,
           bound_rows: list[dict[str, Any]] | None = None,
           operator_rows: list[dict[str, Any]] | None = None,
           operator_figures: list[Path] | None = None,
           steps: list[dict[str, Any]] | None = None,
           modes: list[dict[str, Any]] | None = None,
           varying: list[dict[str, Any]] | None = None) -> str:
    """The text of docs/results.md: one function per section."""
    out = _report_intro(elapsed)
    out += _report_summary(rows, grid, bound_rows, modes)
    out += _report_every_case(rows)
    out += _report_lift_times(rows, bounds, effort)
    if bound_rows:
        out += _report_safe_bound(bound_rows)
    if modes:
        out += _report_setpoint_modes(modes)
    if scenario_lift:
        out += _report_lift_scenario(rows, bounds, scenario_lift)
    out += _report_install(install)
    if operator_rows:
        out += _report_operator(operator_rows, operator_figures or [])
    out += _report_figures(figures, steps, varying)
    return "\n".join(out)


def _report_intro(elapsed: float) -> list[str]:
    """Title, how the numbers were made, what is compared, the cases."""
    from ...control import pathspeed

    tune = pathspeed.DEFAULT_TUNING
    out = [
        "# Results: the panel on its path when drives saturate",
        "",
        "Generated by `wallmo study` (this file, its figures in `docs/results/` and "
        f"`docs/results/study.csv`; {elapsed:.0f} s). Every number below is measured on "
        "`WallMo.ssp` under fmpy's SSP master at a 1 ms communication step, except the "
        "robustness grid, which uses the core's reference simulation (it agrees with the "
        "co-simulation to 1e-9, `tests/system/test_saturation.py`).",
        "",
        "## What is compared",
        "",
        "* **nominal**: s integrates the joystick's speed (Fig. 6), operational-space tracking (Fig. 7).",
        "* **paper**: eqs. 6-10, the slowest saturated joint that moves along the path leads and s is "
        "re-derived from its measured position (`docs/core.md`).",
        "* **robust** (`wallmo.control.pathspeed`): the path speed follows the joystick, but its rate of change "
        "is bounded so that no drive is asked for more than "
        f"{tune.rho:.3g} of its limit. The bounds come from a model tau_i = a_i sdd + b_i of each "
        "joint's effort along the path, identified online from the measured efforts (a Kalman filter: "
        "no mass or inertia is known). s integrates s_dot: no position is slaved to a measurement. "
        f"Rate limits keep the drives' lightly damped modes from ringing into saturation; after a "
        f"saturation the pose error across the path is corrected with {tune.k_normal:g} 1/s. "
        "One tuning for every payload.",
        "",
        "Cases (`wallmo.system.studies.cases`): each primitive at full stick in both directions; Lift up from the "
        f"paper's start pose with the stick held (the run lasts {LIFT_WINDOW:g} times the time-optimal time, as in "
        "Figs. 9 and 11); Lift down, Slide and Move as strokes with a release, so braking at the limits "
        "is part of the case. Start poses keep the stroke inside the joint ranges and holdable at 130 kg. "
        "In every case the nominal controller saturates a drive.",
        "",
        "Path error: Lift uses x and theta, Move y and theta, Slide x and the y(theta) relation "
        "(`wallmo.analysis.path_error`); position in mm, angle in mrad. `wallmo run` and "
        "`wallmo compare` write it in the result CSVs (`path_error_mm`, `angle_error_mrad`).",
        "",
    ]
    return out


def _report_summary(rows, grid, bound_rows=None, modes=None) -> list[str]:
    """The goals met, robust against the others; the held setpoint unless a line says otherwise."""
    robust = _by(rows, strategy="robust")
    worst = max(r["path_error_mm"] for r in robust)
    grid_worst = max(r["path_error_mm"] for r in grid)
    n_ok = sum(r["ok"] for r in robust)
    timed = [r for r in robust if "time_ratio" in r]
    return [
        "## Summary",
        "",
        f"* robust: max path error **{worst:.3g} mm** over the {len(robust)} cases "
        f"(goal {PATH_ERROR_GOAL_MM} mm, stretch {PATH_ERROR_STRETCH_MM} mm); "
        f"{n_ok}/{len(robust)} cases meet every goal of path error, end stops, NaN and switching "
        f"(<= {SWITCH_GOAL_PER_S} in any second).",
        f"* robust over the robustness grid ({len(grid)} cases, {GRID_PAYLOADS[0]:g}-{GRID_PAYLOADS[-1]:g} kg "
        f"in 5 kg steps): max path error {grid_worst:.3g} mm, "
        f"{sum(r['end_stop_s'] > 0 for r in grid)} cases with an end stop, "
        f"max {max(r['switches_per_s'] for r in grid)} switches in a second.",
        "* Lift time to y0 + 0.3 m, robust, against the time-optimal bound: "
        + ", ".join(f"{r['payload_kg']:g} kg at {r['s_max']:g} m/s: {r['time_ratio']:.3f}x"
                    for r in timed)
        + "."
        + ("" if not bound_rows else " Against the safe bound (able to stop inside the joint-limit "
           "guard's segment) at " + f"{BOUND_SPEED:g} m/s: " + ", ".join(
               f"{r['payload_kg']:g} kg: {r['time_ratio_safe']:.3f}x" for r in bound_rows)
           + f" (goal {TIME_GOAL}x, stretch {TIME_STRETCH}x)."),
        *(f"* robust with {m['name']} drive setpoints (`setpoint_mode` {m['mode']}): against the safe bound "
          + ", ".join(f"{r['payload_kg']:g} kg: {r['time_ratio_safe']:.3f}x" for r in m["lift"])
          + f"; max path error {max(r['path_error_mm'] for r in m['study']):.3g} mm over the study's cases, "
          f"{max(r['path_error_mm'] for r in m['grid']):.3g} mm over the grid, "
          f"{sum(r['end_stop_s'] > 0 for r in m['study'] + m['grid'])} cases with an end stop, max "
          f"{max(r['switches_per_s'] for r in m['study'] + m['grid'])} switches in a second."
          for m in (modes or []) if m["mode"] != HELD),
        f"* nominal: max path error {max(r['path_error_mm'] for r in _by(rows, strategy='nominal')):.3g} mm; "
        f"paper: {max(r['path_error_mm'] for r in _by(rows, strategy='paper')):.3g} mm, up to "
        f"{max(r['switches'] for r in _by(rows, strategy='paper'))} leader switches in a case.",
        "",
    ]


def _report_every_case(rows) -> list[str]:
    """One table per payload: every case and strategy."""
    out = [
        "## Every case",
        "",
        "`at limit` is the longest time any one drive spends at its effort limit; `switches` "
        "counts changes of `lead` (paper: the leading joint of eq. 6; robust: the joint whose "
        "effort bound is active, 0 while the joystick sets the speed).",
        "",
    ]
    for m in sorted({r["payload_kg"] for r in rows}):
        out += [f"### {m:g} kg", ""]
        table = []
        for r in _by(rows, payload_kg=m):
            table.append([r["case"], r["strategy"], r["path_error_mm"], r["angle_error_mrad"],
                          r.get("time_ratio", float("nan")), r["at_limit_s"], r["end_stop_s"],
                          r["switches"], r["nan_values"], r["ok"]])
        out += [_table(["case", "strategy", "path error [mm]", "angle error [mrad]",
                        "t(0.3 m) / t*", "at limit [s]", "end stop [s]", "switches", "NaN",
                        "goals"], table), ""]
    return out


def _report_lift_times(rows, bounds, effort) -> list[str]:
    """Lift times against the time-optimal bound; joint 1's effort."""
    timed = [r for r in _by(rows, strategy="robust") if "time_ratio" in r]
    out = [
        "## Lift time against the time-optimal bound",
        "",
        "t* is the least time from rest to y0 + 0.3 m under the torque limits (Table 3) with the "
        "project's dynamics (wallmo.system.studies.time_optimal, numerical integration, agreeing with toppra "
        "to 1e-4); t*(s_max) also keeps ds/dt <= s_max, the joystick's top speed, which binds at "
        "40 kg and 3 m/s.",
        "",
    ]
    table = []
    for r in sorted(timed, key=lambda r: (r["payload_kg"], r["s_max"])):
        b = bounds[r["payload_kg"]]
        others = {s: _by(rows, case=r["case"], payload_kg=r["payload_kg"], strategy=s)[0]
                  for s in STRATEGY_NAMES}
        table.append([r["payload_kg"], r["s_max"], b["free"], b[r["s_max"]], r["lift_time_s"],
                      r["time_ratio"], r["time_ratio_capped"], others["nominal"]["time_ratio"],
                      others["paper"]["time_ratio"]])
    out += [_table(["payload [kg]", "s_max [m/s]", "t* [s]", "t*(s_max) [s]", "robust t [s]",
                    "robust t/t*", "robust t/t*(s_max)", "nominal t/t*", "paper t/t*"], table), ""]
    out += [
        "nominal reaches 0.3 m of y early only because it leaves the path (x and theta drift "
        "by centimetres); paper's 'never' means its run stalls or chatters below 0.3 m.",
        "",
        "Effort of joint 1 (the limiting drive) while robust accelerates, as a share of its limit: "
        + "; ".join(f"{m:g} kg: sampled {e['sampled']:.3f}, delivered {e['delivered']:.3f}"
                    for m, e in effort.items()) + ".",
        "",
    ]
    return out


def _report_lift_scenario(rows, bounds, scenario_lift) -> list[str]:
    """Why `wallmo compare lift` differs from the study's Lift case."""
    m = float(scenarios.get("lift").payload)
    case = next(c for c in cases([m]) if c.timed)
    ramp = case.params(bounds[m]["free"])["ramp"]
    window = case.params(bounds[m]["free"])["stop_time"]
    sc = scenarios.get("lift")
    ours = {r["strategy"]: r for r in _by(rows, case=case.name, payload_kg=m)}
    return [
        f"### The `lift` scenario (`wallmo compare lift`) is not the case {case.name}",
        "",
        f"Both lift {m:g} kg from the paper's start pose at s_max = {case.s_max:g} m/s, but the study's "
        f"case puts the stick to full in {ramp:g} s and runs {window:g} s ({LIFT_WINDOW:g} t*), while the `lift` "
        f"scenario ramps the stick over the paper's {sc.profile.time[1]:g} s and ends at "
        f"{sc.stop_time:g} s. A faster stick asks for more than the drives give sooner, so nominal "
        "leaves the path further, and the paper's law, which reaches 0.3 m within the scenario, "
        "stalls or chatters below it in the case ('never'); robust needs "
        "a little longer than the scenario's window.",
        "",
        _table(["strategy", f"{case.name} path error [mm]", f"{case.name} t(0.3 m) [s]",
                "`lift` path error [mm]", "`lift` t(0.3 m) [s]"],
               [[r["strategy"], ours[r["strategy"]]["path_error_mm"],
                 ours[r["strategy"]]["lift_time_s"], r["path_error_mm"], r["lift_time_s"]]
                for r in scenario_lift]),
        "",
    ]


def _report_install(install) -> list[str]:
    """Install at full stick speed."""
    return [
        "## Install at full stick speed",
        "",
        f"The install scenario with s_max = {INSTALL_S_MAX} (Move m/s, Slide rad/s, Lift m/s) and "
        "shorter stick ramps, which saturate drives.",
        "",
        _table(["stick ramp [s]", "strategy", "path error [mm]", "miss at the rails [mm]",
                "final theta [mrad]", "at limit [s]", "targets hit"],
               [[r["ramp_s"], r["strategy"], r["path_error_mm"], r["target_miss_mm"],
                 r["final_theta_mrad"], r["at_limit_s"], r["targets_hit"]] for r in install]),
        "",
    ]


def _report_setpoint_modes(modes: list[dict[str, Any]]) -> list[str]:
    """Robust's Lift time and path per drive setpoint mode."""
    from ...control import pathspeed

    table, worst = [], []
    for m in modes:
        for r in m["lift"]:
            table.append([m["name"], r["payload_kg"], r["lift_time_s"] / r["time_ratio_safe"], r["lift_time_s"],
                          r["time_ratio_safe"], r["path_error_mm"], r["end_stop_s"]])
        for where, rs in (("study (SSP)", m["study"]), ("grid (core)", m["grid"])):
            bad = max(rs, key=lambda r: r["path_error_mm"])
            worst.append([m["name"], where, len(rs), bad["path_error_mm"], f"{bad['case']} {bad['payload_kg']:g} kg",
                          sum(r["end_stop_s"] > 0 for r in rs), max(r["switches_per_s"] for r in rs),
                          sum(not r["ok"] or r["path_error_mm"] > PATH_ERROR_STRETCH_MM for r in rs)])
    return [
        "### Drive setpoint modes",
        "",
        "The plant's `setpoint_mode` (`wallmo.robot.drives.SETPOINT_MODES`, default 0): **held**, the paper's "
        "drives, hold each speed setpoint over the communication step, so the reference steps at every "
        "communication point and the drive's effort ramps inside the step to its peak at the step's end, "
        "the value the controller sees (90 kg: 0.87 to 0.99 of joint 1's limit within each step while "
        "robust accelerates); **interpolated** drives move the reference linearly from the previous "
        "setpoint to the new one over the step, as servo drives in cyclic synchronous velocity mode do, so "
        "the effort stays nearly constant inside the step and the effort the controller keeps within "
        f"{pathspeed.DEFAULT_TUNING.rho:g} of the limit is the effort the drive gives. The interpolation "
        "puts the drive's mean reference half a step behind its setpoint, so the controller is told the "
        "mode (its own `setpoint_mode`, which the SSD binds with the plant's) and then sends each setpoint "
        "extrapolated half a step from the last two it asked for; the robust tuning is the same, and "
        "nothing of the payload is known. Robust's Lift up at "
        f"{BOUND_SPEED:g} m/s on the SSP against the safe bound (goal {TIME_GOAL:g}x, stretch {TIME_STRETCH:g}x):",
        "",
        _table(["setpoint mode", "payload [kg]", "t*_safe [s]", "robust t [s]", "robust t/t*_safe",
                "path error [mm]", "end stop [s]"], table),
        "",
        "Robust's worst case per mode (`failing` counts cases above the stretch path error of "
        f"{PATH_ERROR_STRETCH_MM:g} mm or failing a goal of the summary):",
        "",
        _table(["setpoint mode", "cases", "n", "max path error [mm]", "where", "with end stop",
                "max switches in 1 s", "failing"], worst),
        "",
    ]


def _report_safe_bound(bound_rows: list[dict[str, Any]]) -> list[str]:
    """Robust's Lift against the free and the safe bound."""
    from . import time_optimal as to

    s_end = to.guard_segment_end()
    xe0 = tuple(forward(LIFT_Q0))
    a_full = min(path_brake(LIFT, s, 0.0, xe0, 1.0)[0] for s in np.linspace(0.0, s_end, 45))
    light = payload_interval(LIFT_Q0, arm_model(DEFAULT.with_payload(40.0)).gravity(*LIFT_Q0))
    a_guard = min(path_brake(LIFT, s, 0.0, xe0, 1.0, payloads=light)[0] for s in np.linspace(0.0, s_end, 45))
    cap_03 = stop_speed(a_full, s_end - scenarios.LIFT_DISTANCE, scenarios.STEP)
    sd_40, a_40 = to.safe_motion_at(40.0, scenarios.LIFT_DISTANCE)
    table = [[r["payload_kg"], r["lift_time_s"] / r["time_ratio"], r["lift_time_s"] / r["time_ratio_safe"],
              r["lift_time_s"], r["time_ratio"], r["time_ratio_safe"], r["path_error_mm"],
              r["end_stop_s"]] for r in bound_rows]
    return [
        "### Against the safe bound",
        "",
        "The controller's joint-limit guard (`wallmo.control.limits`) lets the path go only as far as the arm "
        "can still stop inside the safe workspace (Table 3's ranges less the margins, gravity load "
        f"<= {LOAD_MAX:g} of each limit). Along the Lift from the paper's start pose that segment ends "
        f"at s = {s_end:.4g} m, where q2 reaches its range less {MARGIN[1] * 1000:g} mm. The safe bound "
        "t*_safe is the least time to y0 + 0.3 m of a motion that comes to rest at the segment's end "
        "under the same torque limits (`wallmo.system.studies.time_optimal.safe_lift_time_optimal`; toppra "
        "and the integration of the extremal curves agree to 1e-6 s, `tests/unit/test_time_optimal.py`). "
        f"Robust's Lift up at {BOUND_SPEED:g} m/s on the SSP:",
        "",
        _table(["payload [kg]", "t* [s]", "t*_safe [s]", "robust t [s]", "robust t/t*",
                "robust t/t*_safe", "path error [mm]", "end stop [s]"], table),
        "",
        "Only at the light payloads is the arm fast enough that it must start braking for q2's "
        "range before 0.3 m; from 90 kg on the two bounds are equal. The guard brakes within "
        f"{BRAKE_SHARE:g} of the effort each drive has left after gravity, at the worse end of the payload "
        "interval the controller identifies from its drives' holding efforts at rest (`wallmo.control.payload`; "
        "the whole payload range until then, as the controller is not told the payload): at 40 kg "
        f"{light[0]:g}-{light[1]:g} kg and {a_guard:.3g} m/s^2 along this path, where the whole range's "
        f"worse end gives {a_full:.3g} m/s^2 and would cap the path speed at {cap_03:.3g} m/s at 0.3 m. "
        f"The robust strategy's guards budget up to {SHARE_TRUSTED:g} instead, where the arm model has "
        "explained the drive's measured effort when they first brake (here about "
        f"{a_guard * SHARE_TRUSTED / BRAKE_SHARE:.3g} m/s^2), and the guard on the joystick's demand "
        f"leaves the planner {DEMAND_RISE * 1000:g} ms to build up that brake (docs/mechanisms.md). "
        "The safe optimal motion at 40 kg brakes at up to "
        f"{a_40:.3g} m/s^2 and passes 0.3 m at {sd_40:.3g} m/s.",
        "",
    ]


def _report_operator(rows: list[dict[str, Any]], figures: list[Path]) -> list[str]:
    """The install with an operator in the loop."""
    from ...operation import operator

    sc = scenarios.get("operator")
    open_loop = scenarios.get("install").stop_time
    return [
        "## Install with an operator in the loop",
        "",
        f"The `operator` scenario (`wallmo run operator`): the install of Fig. 5 at the full stick "
        f"speeds s_max = {sc.s_max} (Move m/s, Slide rad/s, Lift m/s), the joystick worked by an "
        "operator who watches the panel (`wallmo.operation.operator`): they act on the pose they saw "
        f"{operator.REACTION_DELAY:g} s ago, know what their hand did with the stick since then, "
        "ask for the speed from which they can still stop at the target (braking at "
        f"{operator.BRAKING} m/s^2, rad/s^2, m/s^2, and {operator.GAIN:g} 1/s near it), and move on "
        f"when the pose they see and the one they expect are within {operator.TOLERANCE[0] * 1e3:g} mm "
        f"(angle {operator.TOLERANCE[2] * 1e3:g} mrad) of the target; the stick changes at most at "
        "the hand's rate and the mode only while alpha = 0. The run lasts half the open-loop "
        f"install's {open_loop:.2f} s ({sc.stop_time:.3f} s); the same operator for every payload and "
        "strategy. `at the rails from` is the time from which the panel top stays within "
        f"{scenarios.POSITION_TOLERANCE * 1e3:g} mm of (rail_x, seat_y) and the panel within "
        f"{scenarios.ANGLE_TOLERANCE * 1e3:g} mrad of vertical to the end of the run.",
        "",
        _table(["payload [kg]", "strategy", "at the rails from [s]", "miss at the end [mm]",
                "final theta [mrad]", "path error [mm]", "end stop [s]", "switches in 1 s",
                "targets hit"],
               [[r["payload_kg"], r["strategy"], r["seated_s"], r["target_miss_mm"],
                 r["final_theta_mrad"], r["path_error_mm"], r["end_stop_s"], r["switches_per_s"],
                 r["targets_hit"]] for r in rows]),
        "",
        "Not at the rails at the end: " + (", ".join(f"{r['strategy']} at {r['payload_kg']:g} kg"
                                                       for r in rows if not r["targets_hit"]) or "none")
        + ". Where nominal and the paper's law saturate a drive, the panel falls behind its reference "
        "(nominal's reference runs on to where the stick sent it; only the operational-space "
        "P term, 0.5 1/s, brings the panel after it), so the panel does not go where the operator "
        "expects from the stick, and they correct only as fast as they see. Robust keeps the panel "
        "with its reference.",
        "",
        *[f"![{f.stem}](results/{f.name})" for f in figures],
        "",
    ]


def _report_figures(figures, steps=None, varying=None) -> list[str]:
    """The figures, the path error against the communication step, the varying step, and the
    pointer to the mechanisms."""
    out = [
        "## Figures",
        "",
        "Each figure shows the strategies side by side (the paper's Figs. 9 and 11): y against "
        "y_ref, the path error, s_dot, and the efforts of the joints that saturate as a share of "
        "their limits.",
        "",
    ]
    out += [f"![{f.stem}](results/{f.name})" for f in figures]
    if steps:
        out += [""] + _step_section(steps)
    if varying:
        out += [""] + _varying_step_section(varying)
    out += ["", "## Why: the mechanisms", "", MECHANISMS_POINTER, ""]
    return out


#: The study's report, written last: a folder without it holds no finished study.
STUDY_MARKER = "results.md"


def run_all(ssp, out_dir, progress: Callable[[str], None] | None = None) -> list[Path]:
    """Run everything, then write <out_dir>/results.md, <out_dir>/results/*.png and study.csv
    (:func:`~.run.publish_outputs`: results.md last; an interrupted or failed study leaves
    the old ones or no results.md, never a mix)."""
    t0 = time.time()
    rows, results, bounds = run_study(ssp, progress=progress)
    if progress:
        progress("robustness grid (core simulation)")
    grid = robustness_grid()
    if progress:
        progress("install at full stick speed")
    install = install_full_speed(ssp)
    effort = {m: effort_use(results[(f"lift+{SPEEDS['lift'][-1]:g}", m, "robust")], m) for m in PAYLOADS}
    if progress:
        progress("communication steps (core simulation)")
    steps = step_table()
    varying = varying_step_table()
    scenario_lift = lift_scenario(ssp)
    bound_rows = lift_bound_rows(ssp, rows)
    if progress:
        progress("install with an operator in the loop")
    operator_rows, operator_results = operator_install(ssp)
    if progress:
        progress("drive setpoint modes")
    modes = setpoint_modes(ssp, rows, grid)

    def write(folder: Path) -> list[Path]:
        fig_dir = folder / "results"
        fig_dir.mkdir(parents=True, exist_ok=True)
        figures = write_plots(results, fig_dir)
        csv_path = fig_dir / "study.csv"
        with open(csv_path, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(dict.fromkeys(k for r in rows for k in r)))
            w.writeheader()
            w.writerows(rows)
        operator_figures = write_operator_plots(operator_results, fig_dir)
        md = folder / STUDY_MARKER
        md.write_text(report(rows, results, bounds, grid, install, effort, figures, time.time() - t0,
                             scenario_lift, bound_rows, operator_rows, operator_figures, steps, modes,
                             varying))
        return [md, csv_path, *figures, *operator_figures]

    return publish_outputs(Path(out_dir), write, marker=STUDY_MARKER)
