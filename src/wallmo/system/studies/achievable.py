"""How fast the co-simulated Lift can be: a hard lower bound, and a time found by optimizing the
path speed offline through the real closed loop.

The goal under test is a Lift to y0 + LIFT_DISTANCE within 1.05 times the safe time-optimal
bound t*_safe (:func:`wallmo.system.studies.time_optimal.safe_lift_time_optimal`: torque limits only,
torques may jump, motion from t = 0, able to stop inside the joint-limit guard's segment).

* :func:`lower_bound`: t*_safe plus :func:`structural_latency`, the time at which the plant first
  acts on a stick that moves at t = 0 under the core simulation's Jacobi stepping
  (:func:`wallmo.simulation.simulate_scenario`). It is measured from the loop itself: a probe
  strategy asks for a path acceleration from its very first call, and the first step over which
  any drive effort leaves its holding value is where the plant acts. No co-simulated Lift, by any
  planner, can be faster: before that time the plant holds still, after it the torque limits rule.
* :func:`achievable`: the best Lift time found with the payload KNOWN, for the path-speed input
  of the closed loop (the same Controller operational-space law, exchange-delay compensation and
  Plant with its velocity-PID drives as the core simulation; the strategy is
  :class:`PlayedProfile`, which plays a path acceleration given per step), subject to: no
  saturation flag and every sampled drive effort within (1 - EFFORT_MARGIN) of its limit, the
  path error (analysis.path_error) within PATH_ERROR_MAX, and at s = 0.3 m a reference speed, and
  at its crossing a panel speed, from which the arm can still stop inside the guard's segment at
  the true payload (:func:`wallmo.system.studies.time_optimal.stop_speed_at`). The motion comes from
  :func:`oracle_profile`, a greedy planner whose model is the closed loop itself (each trial one
  run), and :func:`optimize` refines it on time knots (a trust-region sequential linear program
  on forward differences). What it returns is a feasible motion that was found: an upper bound
  of the best planner's time (a local one).

docs/mechanisms.md ("How fast any path-speed planner can make the Lift") has the table.

Units: s [m], sd [m/s], sdd [m/s^2], t [s].
"""
from __future__ import annotations

import dataclasses
import math
import time
from typing import Any, Sequence

import numpy as np

from ... import analysis, simulation
from ...control.prediction import JACOBI_DELAY
from ...control.primitives import Pose, Primitive
from ...control.strategies.base import Inputs, PathStep, Strategy
from ...operation.scenarios import LIFT_DISTANCE, STEP, Scenario
from ...robot.params import DEFAULT, RobotParams
from ...robot.state import Field
from . import time_optimal as to
from .cases import BOUND_SPEED, LIFT_WINDOW, StudyCase
from .study import PATH_ERROR_STRETCH_MM

#: Share of each effort limit an optimized motion keeps clear of at every sample, so that no
#: saturation flag is set (the flag is the clip at the sample).
EFFORT_MARGIN = 1e-4
#: Largest path error of an optimized motion [m]: the study's stretch goal.
PATH_ERROR_MAX = PATH_ERROR_STRETCH_MM * 1e-3
#: Knot spacing of the path acceleration [s]: finer over the start, where the drives' modes are
#: excited, coarser over the cruise and the brake; and the end of the fine part [s].
KNOT_START, KNOT_CRUISE, START_SPAN = 2e-3, 4e-3, 24e-3
#: The trust-region steps' linear programs keep every constraint at least LP_FLOOR times
#: min(its value, LP_BUFFER) (in the constraints' own units, e.g. 1 - effort share squared).
LP_FLOOR, LP_BUFFER = 0.5, 1e-2
#: The oracle's braking in :func:`achievable`: deceleration as a share of the safe optimum's
#: largest, and the time [s] its path acceleration takes from that largest value to the deceleration.
BRAKE_SHARE_OF_SAFE, BRAKE_RAMP = 0.6, 0.02
#: Path acceleration of the latency probe [m/s^2]: any step the drives can give.
PROBE_SDD = 20.0
#: Relative effort change [of the limit] that shows the plant acting.
ACT_TOL = 1e-9


class PlayedProfile(Strategy):
    """Plays a path acceleration given per control period: call j (j = 0 on the primitive's
    first period) advances s_dot by sdd[j] * h, never faster than the stick has asked for and
    never against it, and s by the new s_dot * h (as the robust strategy integrates). No
    guard: the optimizer imposes the stopping condition itself."""

    name = "played"
    STATE = (Field("calls", int), Field("top"))

    def __init__(self, sdd: Sequence[float], params: RobotParams = DEFAULT, delay: int = JACOBI_DELAY):
        super().__init__(params, delay)
        #: path acceleration per call [m/s^2]; the last value holds beyond the end
        self.sdd = tuple(float(v) for v in sdd)
        self.reset()

    def reset(self) -> None:
        self.calls = 0
        self.top = 0.0

    def path_step(self, prim: Primitive, xe0: Pose, s: float, s_dot: float, s_dot_stick: float,
                  h: float, u: Inputs) -> PathStep:
        a = self.sdd[min(self.calls, len(self.sdd) - 1)]
        self.calls += 1
        self.top = max(self.top, abs(s_dot_stick))
        lo, hi = (0.0, self.top) if s_dot_stick >= 0.0 else (-self.top, 0.0)
        sd = min(max(s_dot + a * h, lo), hi)
        return PathStep(0, s + sd * h, sd)


def lift_case(payload: float, setpoint_mode: int, stop_time: float) -> Scenario:
    """The study's Lift up at the bound speed (stick to full in 0.02 s from t = 0), ``stop_time`` [s]."""
    case = StudyCase("lift", 1, BOUND_SPEED, float(payload))
    return case.scenario(1.0, setpoint_mode=setpoint_mode, stop_time=stop_time)


def structural_latency(setpoint_mode: int = 0, payload: float = 90.0, step: float = STEP) -> float:
    """Time [s] from which the plant can act on a stick that moves at t = 0, found by running
    the loop: a probe asks for PROBE_SDD from its first call, and the first step over which any
    drive effort leaves its holding value (relative ACT_TOL) starts at the latency."""
    sc = dataclasses.replace(lift_case(payload, setpoint_mode, 12 * step), step=step, h_int=step)
    d = simulation.simulate_scenario(sc, PlayedProfile([PROBE_SDD]))
    tau_max = np.asarray(DEFAULT.tau_max)
    tau = np.stack([d["tau1"], d["tau2"], d["tau3"]], axis=1)
    moved = np.any(np.abs(tau - tau[0]) > ACT_TOL * tau_max, axis=1)
    k = int(np.argmax(moved))
    if not moved[k]:
        raise RuntimeError("the plant never acted within the probe")
    return float(d["time"][k - 1])


def lower_bound(payload: float, setpoint_mode: int = 0, step: float = STEP) -> dict[str, float]:
    """{"safe": t*_safe, "latency", "lower": their sum} [s]: no co-simulated Lift is faster."""
    t_safe = to.safe_lift_time_optimal(payload, distance=LIFT_DISTANCE, method="integration")
    lat = structural_latency(setpoint_mode, payload, step)
    return {"safe": t_safe, "latency": lat, "lower": t_safe + lat}


# ---------------------------------------------------------------------------
# one closed-loop run of a profile and its figures


def knot_times(t_end: float, start: float = KNOT_START, cruise: float = KNOT_CRUISE,
               span: float = START_SPAN) -> np.ndarray:
    """Knots [s, from the primitive's first call]: ``start`` apart up to ``span``, then ``cruise``."""
    fine = np.arange(0.0, span, start)
    coarse = np.arange(span, t_end + cruise, cruise)
    return np.concatenate([fine, coarse])


def per_step(knots: np.ndarray, values: np.ndarray, n: int, h: float = STEP) -> np.ndarray:
    """The path acceleration of each of n calls [m/s^2], linear between knots."""
    return np.interp(np.arange(n) * h, knots, values)


@dataclasses.dataclass
class Run:
    """One closed-loop Lift of a profile, cut where the panel first passes y0 + 0.3 m and one
    sample after: ``t_lift`` [s] interpolated between samples, ``t_lift_sampled`` the first
    sample past it (analysis.lift_time; inf if never), ``effort`` the largest |tau| / tau_max per
    joint, ``saturated`` any flag set, ``path_error`` [m], ``sd_ref`` [m/s] the reference's speed
    at s = 0.3 m, ``sd_panel`` [m/s] the panel's at its crossing, ``data`` the rows."""

    t_lift: float
    t_lift_sampled: float
    effort: np.ndarray
    saturated: bool
    path_error: float
    sd_ref: float
    sd_panel: float
    data: np.ndarray
    rows: int


def _crossing(t: np.ndarray, v: np.ndarray, level: float) -> tuple[int, float]:
    """(first index k with v[k] >= level, the time interpolated in [t[k-1], t[k]]); (-1, nan) if none."""
    above = v >= level
    if not above.any():
        return -1, math.nan
    k = int(np.argmax(above))
    if k == 0:
        return 0, float(t[0])
    f = (level - v[k - 1]) / (v[k] - v[k - 1])
    return k, float(t[k - 1] + f * (t[k] - t[k - 1]))


def run_profile(sdd: Sequence[float], payload: float, setpoint_mode: int, stop_time: float,
                tail: int = 1) -> tuple[Run, dict[str, np.ndarray]]:
    """Run the Lift on the per-call path acceleration ``sdd`` [m/s^2] to ``stop_time`` [s]: (the
    Run, the constraint arrays of :func:`optimize`, each >= 0 when met, taken over the rows up to
    ``tail`` samples past the panel's crossing, or all rows if it never crosses)."""
    sc = lift_case(payload, setpoint_mode, stop_time)
    d = simulation.simulate_scenario(sc, PlayedProfile(sdd))
    h = sc.step
    t = d["time"]
    dy = d["y"] - d["y"][0]
    k, t_cross = _crossing(t, dy, LIFT_DISTANCE)
    end = len(d) if k < 0 else min(len(d), k + 1 + tail)
    rows = d[:end]
    if k < 0:   # continue at the last speed: a smooth penalty for a motion too slow for the run
        v_end = max((dy[-1] - dy[-2]) / h, 0.1)
        t_cross = float(t[-1] + (LIFT_DISTANCE - dy[-1]) / v_end)
    tau_max = np.asarray(DEFAULT.tau_max)
    use = np.stack([rows["tau1"], rows["tau2"], rows["tau3"]], axis=1) / tau_max
    pos, _ = analysis.path_error(rows)
    pos = np.nan_to_num(pos, nan=0.0)
    ks, _ = _crossing(rows["s"], rows["s"], LIFT_DISTANCE)
    if ks > 0:
        s0, s1 = rows["s"][ks - 1], rows["s"][ks]
        f = (LIFT_DISTANCE - s0) / (s1 - s0)
        sd_ref = float(rows["s_dot"][ks - 1] + f * (rows["s_dot"][ks] - rows["s_dot"][ks - 1]))
    else:
        sd_ref = float(rows["s_dot"][-1])
    vy = np.gradient(dy[:end], h)
    sd_panel = float(np.interp(t_cross, t[:end], vy)) if k > 0 else float(vy[-1])
    sat = bool(np.any(rows["sat1"]) or np.any(rows["sat2"]) or np.any(rows["sat3"]))
    run = Run(t_cross, analysis.lift_time(d), np.max(np.abs(use), axis=0), sat,
              float(np.max(pos)), sd_ref, sd_panel, d, end)
    lim = (1.0 - EFFORT_MARGIN) ** 2
    cons = {"effort": (lim - use[1:] ** 2).ravel(),
            "path": (PATH_ERROR_MAX ** 2 - pos ** 2) / PATH_ERROR_MAX ** 2}
    return run, cons


def feasible(run: Run, v_stop: float, tol: float = 0.0) -> bool:
    """Whether a run meets the constraints (``v_stop`` [m/s]: the stopping speed at 0.3 m)."""
    return bool(not run.saturated and np.all(run.effort <= 1.0 - EFFORT_MARGIN + tol)
                and run.path_error <= PATH_ERROR_MAX + tol and run.sd_ref <= v_stop + tol
                and run.sd_panel <= v_stop + tol and math.isfinite(run.t_lift_sampled))


# ---------------------------------------------------------------------------
# the optimization


def robust_profile(payload: float, setpoint_mode: int, stop_time: float) -> np.ndarray:
    """The robust strategy's own path acceleration per call [m/s^2] on the same Lift."""
    d = simulation.simulate_scenario(lift_case(payload, setpoint_mode, stop_time), "robust")
    # call j (the controller's step j + 1) writes row j + 2
    return np.diff(d["s_dot"][1:]) / STEP


def knot_basis(knots: np.ndarray, n: int, h: float = STEP) -> np.ndarray:
    """(n, len(knots)) matrix B: per_step(knots, x, n) = B x."""
    return np.stack([per_step(knots, np.eye(len(knots))[i], n, h) for i in range(len(knots))], axis=1)


def constraint_values(run: Run, cons: dict[str, np.ndarray], v_stop: float, rows: int) -> np.ndarray:
    """The constraints of a run as one vector of fixed length (each >= 0 when met): the effort
    and path-error terms of ``rows`` rows (a run cut earlier repeats its last row's), then the
    reference's and the panel's speed at 0.3 m against ``v_stop`` [m/s]."""
    e = cons["effort"].reshape(-1, 3)
    p = cons["path"]
    e = np.vstack([e, np.repeat(e[-1:], max(0, rows - len(e)), axis=0)])[:rows]
    p = np.concatenate([p, np.repeat(p[-1:], max(0, rows + 1 - len(p)))])[:rows + 1]
    return np.concatenate([e.ravel(), p, [(v_stop - run.sd_ref) / v_stop, (v_stop - run.sd_panel) / v_stop]])


def optimize(base: Sequence[float], payload: float, setpoint_mode: int, maxiter: int = 20,
             fd_step: float = -0.05, radius: float = 2.0, min_radius: float = 0.05,
             knots: tuple[float, float, float] = (KNOT_START, KNOT_CRUISE, START_SPAN),
             log: Any = None) -> dict[str, Any]:
    """Refine a feasible path acceleration per call ``base`` [m/s^2] by corrections on knots.

    The profile is base + B x, x the corrections at the knots (``knots``: start spacing, cruise
    spacing, end of the start [s]; linear in between), from x = 0. A trust-region sequential
    linear program: forward differences (``fd_step`` [m/s^2]; negative, since a sampled effort
    at its limit is clipped and has no gradient upwards), one closed-loop run per knot; the
    linear model minimized within a box of ``radius`` [m/s^2] (scipy's HiGHS), each constraint
    kept at least LP_FLOOR min(its value, LP_BUFFER); a step is taken only if the rerun is
    feasible and faster (the box grows by 1.5), else the box halves; at most ``maxiter``
    trials, or until the box is below ``min_radius``. SLSQP's full steps went into saturation
    instead, where the clipped efforts give no gradient. Returns the base's and the best Run,
    the best profile [m/s^2], the times accepted [s] and the wall time [s].
    """
    from scipy.optimize import linprog

    t0 = time.perf_counter()
    base = np.asarray(base, float)
    v_stop = to.stop_speed_at(payload, LIFT_DISTANCE)
    n = len(base)
    stop_time = (n + 2) * STEP
    kt = knot_times(n * STEP, *knots)
    basis = knot_basis(kt, n)

    def evaluate(xv: np.ndarray) -> tuple[Run, dict]:
        return run_profile(base + basis @ xv, payload, setpoint_mode, stop_time)

    x = np.zeros(len(kt))
    warm, cons = evaluate(x)
    if not feasible(warm, v_stop):
        raise ValueError(f"{payload:g} kg mode {setpoint_mode}: the base profile is not feasible")
    rows = warm.rows + 2
    run, c = warm, constraint_values(warm, cons, v_stop, rows)
    history = [run.t_lift]
    r, trials = radius, 0
    while trials < maxiter and r >= min_radius:
        f0 = run.t_lift
        jf = np.zeros(len(x))
        jc = np.zeros((len(c), len(x)))
        for i in range(len(x)):
            xi = x.copy()
            xi[i] += fd_step
            ri, ci = evaluate(xi)
            jf[i] = (ri.t_lift - f0) / fd_step
            jc[:, i] = (constraint_values(ri, ci, v_stop, rows) - c) / fd_step
        while trials < maxiter and r >= min_radius:
            # linearized: min jf d  s.t.  c + jc d >= floor,  |d_i| <= r; the floor keeps the
            # linear model's vertex off the constraints (the efforts are not linear in the knots)
            floor = LP_FLOOR * np.minimum(np.maximum(c, 0.0), LP_BUFFER)
            lp = linprog(jf, A_ub=-jc, b_ub=c - floor, bounds=[(-r, r)] * len(x), method="highs")
            if lp.status != 0:
                r *= 0.5
                continue
            run_new, cons_new = evaluate(x + lp.x)
            trials += 1
            if feasible(run_new, v_stop) and run_new.t_lift < f0:
                x, run = x + lp.x, run_new
                c = constraint_values(run, cons_new, v_stop, rows)
                history.append(run.t_lift)
                r *= 1.5
                if log:
                    log(f"{payload:g} kg mode {setpoint_mode}: trial {trials} t {run.t_lift * 1e3:.3f} ms "
                        f"r {r:.3g} effort {np.round(run.effort, 4)} path {run.path_error * 1e3:.3f} mm")
                break
            r *= 0.5
    return {"payload": payload, "mode": setpoint_mode, "v_stop": v_stop, "warm": warm, "best": run,
            "sdd": base + basis @ x, "history": history, "wall_s": time.perf_counter() - t0}


# ---------------------------------------------------------------------------
# a greedy oracle planner: the warm start of the optimization


def _rows_ok(d: np.ndarray, rows: int) -> bool:
    """Whether the first ``rows`` rows of a run keep every drive unsaturated, every sampled
    effort within (1 - EFFORT_MARGIN) of its limit and the path error within PATH_ERROR_MAX."""
    r = d[:rows]
    if np.any(r["sat1"]) or np.any(r["sat2"]) or np.any(r["sat3"]):
        return False
    use = np.abs(np.stack([r["tau1"], r["tau2"], r["tau3"]], axis=1)) / np.asarray(DEFAULT.tau_max)
    pos, _ = analysis.path_error(r)
    return bool(np.all(use <= 1.0 - EFFORT_MARGIN) and np.nanmax(np.nan_to_num(pos, nan=0.0))
                <= PATH_ERROR_MAX)


def braking_plan(s: float, sd: float, a: float, decel: float, jerk: float, s_target: float,
                 h: float = STEP, n_max: int = 2000) -> tuple[list[float], float]:
    """The path acceleration of the calls from (s [m], sd [m/s]) that start at ``a`` and then
    fall by ``jerk`` * h per call [m/s^3 * s] to ``-decel`` [m/s^2], integrated as
    :class:`PlayedProfile` does, until the reference passes ``s_target`` [m] or stops: (the
    accelerations, the speed [m/s] where it passes ``s_target``, 0 if it stops before)."""
    out = []
    for _ in range(n_max):
        sd_new = max(sd + a * h, 0.0)
        s_new = s + sd_new * h
        out.append(a)
        if s_new >= s_target:
            f = (s_target - s) / max(s_new - s, 1e-15)
            return out, sd + f * (sd_new - sd)
        if sd_new == 0.0:
            return out, 0.0
        s, sd = s_new, sd_new
        a = max(a - jerk * h, -decel)
    return out, sd


def brake_cap(s: float, sd: float, target: tuple[float, float], decel: float, jerk: float,
              a_max: float, h: float = STEP) -> float:
    """Largest path acceleration [m/s^2], at most ``a_max``, of one call from (s [m], sd [m/s])
    from which :func:`braking_plan` still passes target[0] [m] at no more than target[1] [m/s]."""
    s_target, v_target = target
    if s >= s_target or braking_plan(s, sd, a_max, decel, jerk, s_target, h)[1] <= v_target:
        return a_max
    lo, hi = -decel - jerk * h, a_max
    if braking_plan(s, sd, lo, decel, jerk, s_target, h)[1] > v_target:
        return lo
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if braking_plan(s, sd, mid, decel, jerk, s_target, h)[1] <= v_target:
            lo = mid
        else:
            hi = mid
    return lo


def oracle_profile(payload: float, setpoint_mode: int, decel: float, jerk: float,
                   stop: bool = False, lookahead: int = 15, a_max: float = 150.0,
                   iters: int = 10, horizon: float = 1.4) -> np.ndarray:
    """A path acceleration per call [m/s^2] chosen greedily with the true closed loop as its
    model: at each call the largest value (bisected to ``iters`` halvings between the cap and
    0, or the brake) that keeps every drive unsaturated and the panel on its path
    (:func:`_rows_ok`) over ``lookahead`` further calls, which hold it, or follow the braking
    plan from it where :func:`brake_cap` binds (``decel`` [m/s^2], ``jerk`` [m/s^3]). The
    braking target is the stopping speed at 0.3 m less two steps of ``decel`` (the panel lags
    the reference), or with ``stop`` rest at the guard's segment end, the whole stop then
    played through the loop. Ends ``lookahead`` calls after the reference has passed 0.3 m
    (with ``stop``: after it has come to rest). Each trial is one run from t = 0."""
    if stop:
        target = (to.guard_segment_end(), 0.0)
    else:
        target = (LIFT_DISTANCE, to.stop_speed_at(payload, LIFT_DISTANCE) - 2.0 * STEP * decel)
    n_max = int(math.ceil(horizon * to.safe_lift_time_optimal(payload, method="integration") / STEP))
    if stop:
        n_max *= 2
    sdd: list[float] = []
    s = sd = 0.0
    past = 0

    def trial(a: float, braking: bool) -> tuple[bool, np.ndarray]:
        j = len(sdd)
        rows = j + lookahead + 4
        if braking:
            sd1 = max(sd + a * STEP, 0.0)
            rest = braking_plan(s + sd1 * STEP, sd1, max(a - jerk * STEP, -decel), decel, jerk,
                                target[0])[0]
            future = [a] + (rest + [-decel] * lookahead)[:lookahead]
        else:
            future = [a] * (lookahead + 1)
        d = simulation.simulate_scenario(lift_case(payload, setpoint_mode, rows * STEP),
                                         PlayedProfile(sdd + future))
        return _rows_ok(d, rows + 1), d

    while len(sdd) < n_max and past < lookahead:
        j = len(sdd)
        hi = brake_cap(s, sd, target, decel, jerk, a_max)
        braking = hi < a_max
        ok, d = trial(hi, braking)
        a = hi
        if not ok:
            lo = min(0.0, hi)
            ok_lo, d_lo = trial(lo, braking)
            if not ok_lo:       # not even holding the speed keeps the limits: brake harder
                lo = max(-a_max, lo - decel)
                ok_lo, d_lo = trial(lo, braking)
            a, d = lo, d_lo
            for _ in range(iters):
                mid = 0.5 * (a + hi)
                ok_mid, d_mid = trial(mid, braking)
                if ok_mid:
                    a, d = mid, d_mid
                else:
                    hi = mid
        sdd.append(a)
        s, sd = float(d["s"][j + 2]), float(d["s_dot"][j + 2])
        if s >= LIFT_DISTANCE and (not stop or sd <= 0.0):
            past += 1
    return np.asarray(sdd)



def achievable(payload: float, setpoint_mode: int, refine: int = 20, stop: bool = False,
               log: Any = None) -> dict[str, Any]:
    """The table row of one payload [kg] and setpoint mode: the bounds, robust's run, the
    oracle's profile (``stop``: see :func:`oracle_profile`) and its refinement by
    :func:`optimize` (``refine`` trials), times [s]."""
    b = lower_bound(payload, setpoint_mode)
    a_safe = to.safe_brake_max(payload)
    decel = BRAKE_SHARE_OF_SAFE * a_safe
    prof = oracle_profile(payload, setpoint_mode, decel, (a_safe + decel) / BRAKE_RAMP, stop=stop)
    robust = simulation.simulate_scenario(
        lift_case(payload, setpoint_mode, math.ceil(LIFT_WINDOW * b["safe"] / STEP) * STEP), "robust")
    out = optimize(prof, payload, setpoint_mode, maxiter=refine, log=log) if refine else None
    oracle_run = run_profile(prof, payload, setpoint_mode, (len(prof) + 2) * STEP)[0]
    best = out["best"] if out else oracle_run
    return {"payload": payload, "mode": setpoint_mode, **b, "v_stop": to.stop_speed_at(payload),
            "robust": analysis.lift_time(robust), "oracle": oracle_run, "best": best,
            "feasible": feasible(best, to.stop_speed_at(payload)),
            "sdd": out["sdd"] if out else prof, "oracle_sdd": prof, "robust_data": robust}
