"""Time-optimal traversal of WallMo's Lift path under the joint torque limits.

The tool pose moves straight up from x_e0 = forward(q0):

    beta(s) = (x0, y0 + s, theta0),   s in [0, distance]   [m]

along the joint path q(s) = inverse(beta(s)), starting at rest (ds/dt = 0 at
s = 0), subject to |tau_i| <= tau_max_i (Table 3: 1000 N.m, 3600 N, 412 N.m)
with the project's own dynamics tau = M qdd + V + g + F (viscous friction
F = k_f qd, Table 4).  The end velocity is free (maximal) unless ``sd_end``
is given.

Along the path, with ' = d/ds,

    tau(s) = m(s) sdd + c(s) sd^2 + g(s) + f(s) sd
    m = M q',   c = M q'' + V(q, q'),   g = g(q),   f = k_f * q'

(V is quadratic in qd, so V(q, q' sd) = V(q, q') sd^2).  q' = J^-1 dbeta/ds and
q'' = -J^-1 (dJ/ds) q' are analytic (dbeta/ds = (0, 1, 0) is constant).

Two independent solvers:

* ``method="toppra"`` - toppra 0.6 (TOPPRA, reachability analysis) on a
  custom analytic :class:`LiftPath` with a uniform grid of ``grid``
  intervals.  toppra's torque constraint is a sdd + b sd^2 + c: it cannot
  represent a term linear in sd.  An inverse-dynamics callback that
  includes the viscous friction (k_f qd) ends up in b, i.e. toppra then
  models friction as k_f q' sd^2 (``friction="quadratic"``).  The exact
  viscous term (``friction="viscous"``, default) is handled by a fixed
  point: friction k_f q'(s) sd_prev(s) is passed as toppra's path-only
  ``custom_term`` with sd_prev from the previous solve (the time converges
  to 1e-10 in 5 solves; friction is < 0.3 % of every torque here).  The end is made free by
  starting toppra's backward (controllable-set) pass from
  x_N in [0, X_max] instead of toppra's pinned {sd_end^2}.
* ``method="integration"`` - the classical numerical-integration method
  (Bobrow / Shin-McKay): integrate the maximal path acceleration
  sdd = beta(s, sd) forward in time from rest with an adaptive RK
  integrator, stopping at s = distance, and check that the curve never
  meets the maximum-velocity curve (alpha(s, sd) = beta(s, sd)).  With a
  pinned ``sd_end`` a minimal-acceleration curve is integrated backward from
  the end and the switch is at the intersection.  ``grid`` is irrelevant
  here (the integrator is adaptive); it is accepted for a uniform signature.

The **safe** bound (:func:`safe_lift_time_optimal`) asks in addition that the
arm can still stop inside the controller's joint-limit guard: the path is the
guard's segment [0, s_hi] (:func:`guard_segment_end`; from the Lift start pose
q2's range less its margin ends it), the end speed is pinned to 0 there, and
the time is taken where that motion passes ``distance``.  toppra gives it from
its profile (sd^2 linear in s within an interval), the integration from the
forward and backward curves and their switch point.

Units: s [m], sd [m/s], sdd [m/s^2], t [s], torques [N.m, N, N.m].

``python bench/time_optimal.py`` prints the table of times, the grid convergence and the
conditions.  scipy is a dependency of wallmo; toppra (``method="toppra"``) is optional.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from ...operation.scenarios import LIFT_DISTANCE, LIFT_Q0
from ...robot.arrays import jacobian_dot, mass_matrix
from ...robot.dynamics import bias_terms
from ...robot.kinematics import forward, inverse, solve_jacobian
from ...robot.params import DEFAULT, RobotParams

#: Default toppra grid (number of intervals) for :func:`lift_time_optimal`.
DEFAULT_GRID = 2000
#: Cap on the squared end path velocity of the free end [m^2/s^2] (sd <= 100 m/s;
#: the motions reach <= 4.6 m/s, so never active here).
_X_END_CAP = 1.0e4
FRICTION_MODES = ("viscous", "quadratic", "none")


# ---------------------------------------------------------------------------
# geometry: the Lift path in joint space


def lift_joint_path(s: float, q0: Sequence[float] = LIFT_Q0, p: RobotParams = DEFAULT):
    """(q, q', q'') at path parameter s [m] of the Lift from q0.

    q [rad, m, rad]; q' = dq/ds = J^-1 (0, 1, 0) [rad/m, 1, rad/m];
    q'' = d2q/ds2 = -J^-1 (dJ/ds) q' [rad/m^2, 1/m, rad/m^2].
    """
    x0, y0, th0 = forward(q0, p)
    q = inverse((x0, y0 + s, th0), p, check_limits=False)
    qs = solve_jacobian(q, (0.0, 1.0, 0.0), p)
    jd = jacobian_dot(q, qs, p)                       # dJ/ds for "qd" = q'
    qss = solve_jacobian(q, tuple(-(jd @ np.asarray(qs))), p)
    return np.asarray(q), np.asarray(qs), np.asarray(qss)


def _import_toppra():
    """toppra, or ImportError saying how to get it (it is optional)."""
    try:
        import toppra
    except ImportError:
        raise ImportError("method='toppra' needs the toppra package (pip install toppra, or "
                          "pip install 'wallmo[test]'); method='integration' needs only scipy") from None
    return toppra


def _toppra_path_class():
    toppra = _import_toppra()

    class LiftPath(toppra.interpolator.AbstractGeometricPath):
        """Analytic toppra path q(s) of the Lift (s in [0, distance] m)."""

        def __init__(self, distance: float, q0=LIFT_Q0, p: RobotParams = DEFAULT):
            self._distance = float(distance)
            self._q0 = tuple(float(v) for v in q0)
            self._p = p

        def __call__(self, path_positions, order: int = 0):
            ss = np.asarray(path_positions, dtype=float)
            out = np.array([lift_joint_path(float(s), self._q0, self._p)[order]
                            for s in np.atleast_1d(ss)])
            return out[0] if ss.ndim == 0 else out

        @property
        def dof(self) -> int:
            return 3

        @property
        def path_interval(self):
            return np.array([0.0, self._distance])

    return LiftPath


# ---------------------------------------------------------------------------
# path dynamics coefficients (shared by both methods and the checks)


def path_coefficients(s: float, q0=LIFT_Q0, p: RobotParams = DEFAULT):
    """(m, c, g, f) of tau = m sdd + c sd^2 + g + f sd at path parameter s [m]."""
    q, qs, qss = lift_joint_path(s, q0, p)
    M = mass_matrix(q, p)
    g = np.array(bias_terms(q, (0.0, 0.0, 0.0), p, friction=False))
    v = np.array(bias_terms(q, qs, p, friction=False)) - g    # V(q, q'), quadratic in q'
    m = M @ qs
    c = M @ qss + v
    f = np.asarray(p.k_f) * qs
    return m, c, g, f


def torques_along(s: np.ndarray, sd: np.ndarray, sdd: np.ndarray, q0=LIFT_Q0,
                  p: RobotParams = DEFAULT) -> np.ndarray:
    """Joint torques (n, 3) [N.m, N, N.m] of the motion (s, sd, sdd) with viscous friction."""
    out = []
    for si, v, a in zip(s, sd, sdd):
        m, c, g, f = path_coefficients(float(si), q0, p)
        out.append(m * a + c * v * v + g + f * v)
    return np.array(out)


# ---------------------------------------------------------------------------
# method 1: toppra


def _toppra_solve(distance, q0, p, grid, friction, sd_end, return_profile=False):
    _import_toppra()
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    LiftPath = _toppra_path_class()
    path = LiftPath(distance, q0, p)
    gridpoints = np.linspace(0.0, distance, int(grid) + 1)
    tau_lim = np.array([[-t, t] for t in p.tau_max])
    kf = np.asarray(p.k_f)

    def inv_dyn_no_friction(q, qd, qdd):
        return mass_matrix(q, p) @ qdd + np.array(bias_terms(q, qd, p, friction=False))

    def inv_dyn_with_friction(q, qd, qdd):
        # The project's inverse dynamics incl. viscous k_f qd.  toppra calls it as
        # inv_dyn(q, q', q'') - inv_dyn(q, 0, 0) for the sd^2 coefficient, so the
        # friction lands there: k_f q' sd^2 instead of k_f q' sd.
        return mass_matrix(q, p) @ qdd + np.array(bias_terms(q, qd, p, friction=True))

    class FreeEndTOPPRA(algo.TOPPRA):
        """TOPPRA with the terminal set x_N in [sd_end_lo^2, sd_end_hi^2]."""

        end_range = (0.0, math.sqrt(_X_END_CAP))

        def compute_controllable_sets(self, sdmin, sdmax):
            return super().compute_controllable_sets(*self.end_range)

    ds = np.diff(gridpoints)
    sd_prev, t_prev = None, None
    # "viscous": fixed point on the friction term k_f q'(s) sd(s); sd_prev = 0 first.
    max_iter = 1 if friction != "viscous" else 10
    for _ in range(max_iter):
        if friction == "quadratic":
            pc = constraint.JointTorqueConstraint(inv_dyn_with_friction, tau_lim, np.zeros(3))
        elif friction == "none":
            pc = constraint.JointTorqueConstraint(inv_dyn_no_friction, tau_lim, np.zeros(3))
        else:
            sd_ref = np.zeros_like(gridpoints) if sd_prev is None else sd_prev

            def custom_term(path_, s, _sd=sd_ref):
                return kf * path_(s, 1) * np.interp(s, gridpoints, _sd)

            pc = constraint.SecondOrderConstraint(
                inv_dyn_no_friction, lambda _q: np.vstack((np.eye(3), -np.eye(3))),
                lambda _q: np.concatenate((tau_lim[:, 1], -tau_lim[:, 0])), 3,
                custom_term=custom_term,
                discretization_scheme=constraint.DiscretizationType.Collocation)
        inst = FreeEndTOPPRA([pc], path, gridpoints=gridpoints, solver_wrapper="seidel")
        if sd_end is not None:
            inst.end_range = (float(sd_end), float(sd_end))
        sdd, sd, _ = inst.compute_parameterization(0.0, 0.0 if sd_end is None else float(sd_end))
        if sd is None or np.isnan(sd).any():
            raise RuntimeError(f"toppra failed (return code {inst.problem_data.return_code})")
        # x = sd^2 is piecewise linear in s (constant sdd per interval): dt = 2 ds / (sd_i + sd_i+1)
        t = float(np.sum(2.0 * ds / (sd[:-1] + sd[1:])))
        sd_prev = sd
        if t_prev is not None and abs(t - t_prev) <= 1e-10 * t:
            break
        t_prev = t
    if return_profile:
        return t, gridpoints, sd, sdd
    return t


# ---------------------------------------------------------------------------
# method 2: numerical integration of the extremal curves


def _accel_bounds(s, sd, q0, p, friction):
    """(alpha, beta, i_alpha, i_beta): feasible sdd interval [m/s^2] at (s, sd) and the
    0-based joints whose torque limit sets each end (alpha > beta: infeasible)."""
    m, c, g, f = path_coefficients(s, q0, p)
    if friction == "viscous":
        rest = c * sd * sd + g + f * sd
    elif friction == "quadratic":
        rest = (c + f) * sd * sd + g
    else:
        rest = c * sd * sd + g
    tmax = np.asarray(p.tau_max)
    lo, hi = -math.inf, math.inf
    ilo = ihi = -1
    for i in range(3):
        if abs(m[i]) < 1e-12:
            if abs(rest[i]) > tmax[i]:
                return math.inf, -math.inf, -1, -1
            continue
        a = (-tmax[i] - rest[i]) / m[i]
        b = (tmax[i] - rest[i]) / m[i]
        if m[i] < 0:
            a, b = b, a
        if a > lo:
            lo, ilo = a, i
        if b < hi:
            hi, ihi = b, i
    return lo, hi, ilo, ihi


def _integrate(distance, q0, p, friction, sd_end, rtol=1e-10, atol=1e-12, sd_max=None,
               at=None):
    """Max-acceleration curve from rest; optional backward min-acceleration curve.

    ``sd_max`` caps the path speed (the joystick's s_max): the curve then
    cruises at sd_max from where it reaches it (checked to be feasible).
    ``at`` (with ``sd_end``): return the time at which the optimal motion passes
    s = at [m] instead of the time to the end.
    Returns (the time to the end of the path [s], or to ``at``; the forward curve).
    """
    sol = _forward_curve(distance, q0, p, friction, rtol, atol, sd_max)
    if sd_max is not None and sol.t_events[2].size:
        if sd_end is not None:
            raise ValueError("sd_max and sd_end cannot be combined")
        return _cruise_time(sol, distance, q0, p, friction, sd_max), sol
    if sol.t_events[1].size:
        raise RuntimeError(
            f"max-acceleration curve meets the maximum-velocity curve at s = "
            f"{sol.y_events[1][0][0]:.6g} m: switching points would be needed")
    if not sol.t_events[0].size:
        raise RuntimeError("end of path not reached")
    t_fwd = float(sol.t_events[0][0])
    if sd_end is None:
        return t_fwd, sol
    # Pinned end velocity: integrate the min-acceleration curve backward in time from the end.
    sd_fwd_end = float(sol.y_events[0][0][1])
    if sd_end > sd_fwd_end + 1e-12:
        raise ValueError(f"sd_end = {sd_end} m/s is not reachable (max {sd_fwd_end:.6g} m/s)")
    solb, y0, h = _backward_curve(distance, q0, p, friction, sd_end, sd_fwd_end, rtol, atol)
    return _switch_time(sol, solb, y0, h, distance, at), sol


def _hits_mvc(q0, p, friction):
    """solve_ivp event: the curve meets the maximum-velocity curve (the bounds cross)."""
    def hit_mvc(t, y):
        lo, hi, _, _ = _accel_bounds(y[0], y[1], q0, p, friction)
        return hi - lo
    hit_mvc.terminal = True
    hit_mvc.direction = -1
    return hit_mvc


def _forward_curve(distance, q0, p, friction, rtol, atol, sd_max):
    """The max-acceleration curve from rest, to the end of the path, the maximum-velocity
    curve or sd_max (events 0, 1, 2), whichever comes first."""
    def fwd(t, y):
        lo, hi, _, _ = _accel_bounds(y[0], y[1], q0, p, friction)
        return [y[1], hi]

    def reach_end(t, y):
        return y[0] - distance
    reach_end.terminal = True
    reach_end.direction = 1

    def cap(t, y):
        return y[1] - (math.inf if sd_max is None else sd_max)
    cap.terminal = True
    cap.direction = 1

    _, hi0, _, _ = _accel_bounds(0.0, 0.0, q0, p, friction)
    if not hi0 > 0.0:
        raise RuntimeError("the arm cannot accelerate along the path from rest")
    return solve_ivp(fwd, (0.0, 10.0), [0.0, 0.0], method="DOP853", rtol=rtol, atol=atol,
                     events=(reach_end, _hits_mvc(q0, p, friction), cap), dense_output=True)


def _cruise_time(sol, distance, q0, p, friction, sd_max) -> float:
    """Time to the end [s] of the forward curve ``sol`` that reached sd_max and then cruises
    at it; RuntimeError where cruising is infeasible."""
    t_cap, s_cap = float(sol.t_events[2][0]), float(sol.y_events[2][0][0])
    for s_i in np.linspace(s_cap, distance, 21):
        lo, hi, _, _ = _accel_bounds(float(s_i), sd_max, q0, p, friction)
        if not lo <= 0.0 <= hi:
            raise RuntimeError(f"cruising at sd_max = {sd_max} m/s is infeasible at s = {s_i:.4g} m")
    return t_cap + (distance - s_cap) / sd_max


def _backward_curve(distance, q0, p, friction, sd_end, sd_fwd_end, rtol, atol):
    """The min-acceleration curve backward in time from (distance, sd_end): (its solution,
    its start [s, sd], the time h [s] spent leaving rest if sd_end is 0)."""
    def bwd(t, y):   # time runs backwards: d/d(-t)
        lo, hi, _, _ = _accel_bounds(y[0], y[1], q0, p, friction)
        return [-y[1], -lo]

    def start(t, y):
        return y[0]
    start.terminal = True

    def too_fast(t, y):
        return y[1] - 2.0 * sd_fwd_end - 1.0
    too_fast.terminal = True

    h = 0.0
    y0 = [distance, float(sd_end)]
    if sd_end == 0.0:  # leave the singular point (rest) along the min-acceleration curve
        lo, _, _, _ = _accel_bounds(distance, 0.0, q0, p, friction)
        h = 1e-7
        y0 = [distance - 0.5 * (-lo) * h * h, -lo * h]
    solb = solve_ivp(bwd, (0.0, 10.0), y0, method="DOP853", rtol=rtol, atol=atol,
                     events=(start, too_fast, _hits_mvc(q0, p, friction)), dense_output=True)
    if solb.t_events[2].size:
        raise RuntimeError("min-acceleration curve meets the maximum-velocity curve: "
                           "switching points would be needed")
    return solb, y0, h


def _switch_time(sol, solb, y0, h, distance, at=None) -> float:
    """Time to the end [s] through the switch from the forward curve ``sol`` to the backward
    curve ``solb`` (started at ``y0`` after ``h`` [s]), where their speeds meet; with ``at``,
    the time at which the motion passes s = at [m] of the path of length ``distance`` [m]."""
    t_f_end, t_b_end = float(sol.t_events[0][0]), float(solb.t[-1])

    def t_at(curve, s_target, t_hi):
        # s(t) is monotone on each curve: invert it by bracketing root finding
        f = (lambda t: curve.sol(t)[0] - s_target)
        f0, f1 = f(0.0), f(t_hi)
        if f0 == 0.0 or f1 == 0.0 or (f0 > 0) == (f1 > 0):   # at an end (round-off)
            return 0.0 if abs(f0) <= abs(f1) else t_hi
        return brentq(f, 0.0, t_hi, xtol=1e-15, rtol=1e-15)

    def gap(s):
        tf = t_at(sol, s, t_f_end)
        tb = t_at(solb, s, t_b_end)
        return solb.sol(tb)[1] - sol.sol(tf)[1]

    s_lo = max(float(solb.y[0][-1]), 0.0) + 1e-12
    s_sw = brentq(gap, s_lo, y0[0], xtol=1e-15, rtol=1e-14)
    t_total = t_at(sol, s_sw, t_f_end) + t_at(solb, s_sw, t_b_end) + h
    if at is None or at >= distance:
        return t_total
    # before the switch the motion is the forward curve; after it, the backward one
    if at <= s_sw:
        return t_at(sol, float(at), t_f_end)
    if at < y0[0]:
        return t_total - (t_at(solb, float(at), t_b_end) + h)
    # inside the first h of the stop, at constant deceleration: remaining s ~ (remaining t)^2
    return t_total - h * math.sqrt(max(distance - at, 0.0) / (distance - y0[0]))


# ---------------------------------------------------------------------------
# public API


def lift_time_optimal(payload: float, distance: float = LIFT_DISTANCE, q0=LIFT_Q0,
                      grid: int = DEFAULT_GRID, method: str = "toppra",
                      friction: str = "viscous", sd_end: float | None = None,
                      p: RobotParams = DEFAULT, sd_max: float | None = None) -> float:
    """Minimal time [s] to traverse the Lift path of ``distance`` [m] from rest.

    Parameters
    ----------
    payload: mass m3 of link 3 with its glass [kg].
    distance: lift height (path length of the tool frame) [m].
    q0: start joints (q1 [rad], q2 [m], q3 [rad]); the path starts at rest.
    grid: number of uniform grid intervals for toppra (ignored by "integration").
    method: "toppra" (reachability analysis) or "integration" (extremal curves).
    friction: "viscous" (exact k_f qd, default), "quadratic" (k_f q' sd^2, what
        a toppra torque callback that includes friction computes) or "none".
    sd_end: end path velocity [m/s]; None (default) leaves it free (maximal).
    p: robot parameters; the payload replaces p.m3.
    sd_max: path speed cap [m/s] (the joystick's s_max); "integration" only.
    """
    if friction not in FRICTION_MODES:
        raise ValueError(f"friction must be one of {FRICTION_MODES}, got {friction!r}")
    pp = p.with_payload(payload)
    q0 = tuple(float(v) for v in q0)
    if method == "toppra":
        if sd_max is not None:
            raise ValueError("sd_max is implemented by method='integration' only")
        return _toppra_solve(float(distance), q0, pp, grid, friction, sd_end)
    if method == "integration":
        return _integrate(float(distance), q0, pp, friction, sd_end, sd_max=sd_max)[0]
    raise ValueError(f"method must be 'toppra' or 'integration', got {method!r}")


def profile_time_at(gridpoints: np.ndarray, sd: np.ndarray, sdd: np.ndarray, at: float) -> float:
    """Time [s] at which a toppra profile (sd [m/s] at the grid points, constant sdd [m/s^2]
    per interval) passes s = ``at`` [m]: within an interval sd^2 is linear in s, so
    dt = 2 ds / (sd_i + sd(s))."""
    ds = np.diff(gridpoints)
    k = int(np.searchsorted(gridpoints, at, side="right")) - 1
    k = min(max(k, 0), len(ds) - 1)
    t = float(np.sum(2.0 * ds[:k] / (sd[:k] + sd[1:k + 1])))
    part = at - gridpoints[k]
    if part > 0.0:
        sd_at = math.sqrt(max(sd[k] ** 2 + 2.0 * sdd[k] * part, 0.0))
        t += 2.0 * part / (sd[k] + sd_at)
    return t


def guard_segment_end(q0=LIFT_Q0, p: RobotParams = DEFAULT) -> float:
    """End s_hi [m] of the joint-limit guard's allowed segment along the Lift from q0
    (:func:`wallmo.control.limits.path_interval`: Table 3's ranges less MARGIN, gravity load <= LOAD_MAX)."""
    from ...control.limits import path_interval
    from ...control.primitives import LIFT

    return path_interval(LIFT, tuple(float(v) for v in forward(q0, p)), p)[1]


def safe_lift_time_optimal(payload: float, distance: float = LIFT_DISTANCE, q0=LIFT_Q0,
                           grid: int = DEFAULT_GRID, method: str = "toppra",
                           p: RobotParams = DEFAULT) -> float:
    """Minimal time [s] from rest to ``distance`` [m] up the Lift such that the arm can still
    stop inside the joint-limit guard's segment: the optimal motion along the segment
    [0, guard_segment_end(q0)] with zero speed at its end, timed where it passes ``distance``.

    Same dynamics, limits and methods as :func:`lift_time_optimal` (viscous friction).
    """
    pp = p.with_payload(payload)
    q0 = tuple(float(v) for v in q0)
    s_end = guard_segment_end(q0, p)
    if not 0.0 < distance <= s_end:
        raise ValueError(f"distance = {distance} m is outside the guard's segment (0, {s_end:.6g}] m")
    if method == "toppra":
        _, gridpoints, sd, sdd = _toppra_solve(s_end, q0, pp, grid, "viscous", 0.0,
                                               return_profile=True)
        return profile_time_at(gridpoints, sd, sdd, float(distance))
    if method == "integration":
        return _integrate(s_end, q0, pp, "viscous", 0.0, at=float(distance))[0]
    raise ValueError(f"method must be 'toppra' or 'integration', got {method!r}")


def safe_motion_at(payload: float, at: float, q0=LIFT_Q0, grid: int = DEFAULT_GRID,
                   p: RobotParams = DEFAULT, method: str = "integration") -> tuple[float, float]:
    """(path speed [m/s] where the safe optimal motion passes s = ``at`` [m], its largest
    deceleration [m/s^2] on the way to rest at the guard's segment end).

    ``method``: "integration" (the extremal curves, the study's; scipy only) or "toppra" (its
    profile on ``grid`` intervals, the optional cross-check)."""
    if method == "toppra":
        s_end = guard_segment_end(q0, p)
        _, s, sd, sdd = _toppra_solve(s_end, tuple(float(v) for v in q0), p.with_payload(payload), grid,
                                      "viscous", 0.0, return_profile=True)
        return float(np.interp(at, s, sd)), float(-np.min(sdd))
    if method != "integration":
        raise ValueError(f"method must be 'toppra' or 'integration', got {method!r}")
    s_end, sol, solb, _, _ = _safe_curves(payload, q0, p)
    if not 0.0 <= at <= s_end:
        raise ValueError(f"at = {at} m is outside the guard's segment [0, {s_end:.6g}] m")
    pp = p.with_payload(payload)
    q0 = tuple(float(v) for v in q0)
    t_fwd = float(sol.t[-1])

    def forward_speed(s: float) -> float:
        if s >= float(sol.y[0][-1]):
            return math.inf            # beyond where the max-acceleration curve was integrated
        return float(sol.sol(brentq(lambda t: sol.sol(t)[0] - s, 0.0, t_fwd, xtol=1e-15, rtol=1e-15))[1])

    # the motion accelerates on the forward curve until it meets the stop (the backward
    # curve), so its speed is the lower of the two; it brakes along the stop from there on
    speed = min(forward_speed(at), stop_speed_at(payload, at, q0, p))
    ts = np.linspace(0.0, float(solb.t[-1]), 400)
    s_b, sd_b = solb.sol(ts)
    braking = [(float(a), float(v)) for a, v in zip(s_b, sd_b) if 0.0 <= a and v <= forward_speed(float(a))]
    decel = max(-_accel_bounds(a, v, q0, pp, "viscous")[0] for a, v in braking)
    return float(speed), float(decel)


def limiting_joints(payload: float, distance: float = LIFT_DISTANCE, q0=LIFT_Q0, n: int = 7,
                    p: RobotParams = DEFAULT):
    """Sample the optimal (integration, viscous, end free) motion at n instants.

    Rows (t [s], s [m], sd [m/s], tau [N.m, N, N.m], i) where i is the 0-based
    joint whose torque limit sets the maximal acceleration there.
    """
    pp = p.with_payload(payload)
    t_end, sol = _integrate(float(distance), tuple(q0), pp, "viscous", None)
    rows = []
    for t in np.linspace(0.0, t_end, n):
        s, sd = sol.sol(t)
        s = min(max(float(s), 0.0), distance)
        lo, hi, ilo, ihi = _accel_bounds(s, float(sd), q0, pp, "viscous")
        tau = torques_along(np.array([s]), np.array([sd]), np.array([hi]), q0, pp)[0]
        rows.append((float(t), s, float(sd), tau, ihi))
    return rows


def max_velocity_curve(s: float, payload: float, q0=LIFT_Q0, p: RobotParams = DEFAULT,
                       friction: str = "viscous", sd_hi: float = 100.0) -> float:
    """Maximum-velocity curve: largest sd [m/s] at s [m] with a feasible sdd (alpha <= beta).

    Returns ``sd_hi`` if every sd up to it is feasible.  On the Lift it lies at
    45-106 m/s, far above the <= 4.6 m/s the optimal motions reach.
    """
    pp = p.with_payload(payload)

    def gap(v):
        lo, hi, _, _ = _accel_bounds(s, v, tuple(q0), pp, friction)
        return hi - lo
    if gap(sd_hi) >= 0:
        return sd_hi
    return brentq(gap, 0.0, sd_hi, xtol=1e-12)


def _safe_curves(payload: float, q0, p: RobotParams, rtol: float = 1e-10, atol: float = 1e-12):
    """(guard segment end s_hi [m], forward max-acceleration curve from rest, backward
    min-acceleration curve from rest at s_hi, its start, the time it spends leaving rest)."""
    pp = p.with_payload(payload)
    q0 = tuple(float(v) for v in q0)
    s_end = guard_segment_end(q0, p)
    sol = _forward_curve(s_end, q0, pp, "viscous", rtol, atol, None)
    sd_fwd_end = float(sol.y_events[0][0][1]) if sol.t_events[0].size else float(sol.y[1][-1])
    solb, y0, h = _backward_curve(s_end, q0, pp, "viscous", 0.0, sd_fwd_end, rtol, atol)
    return s_end, sol, solb, y0, h


def stop_speed_at(payload: float, at: float = LIFT_DISTANCE, q0=LIFT_Q0,
                  p: RobotParams = DEFAULT) -> float:
    """Largest path speed [m/s] at s = ``at`` [m] up the Lift from which the arm can still stop
    inside the joint-limit guard's segment under the torque limits (the edge of the controllable
    set: the min-acceleration curve integrated back from rest at the segment's end), the
    condition :func:`safe_lift_time_optimal` meets where it passes ``at``."""
    s_end, _, solb, y0, _ = _safe_curves(payload, q0, p)
    if not 0.0 <= at <= s_end:
        raise ValueError(f"at = {at} m is outside the guard's segment [0, {s_end:.6g}] m")
    if at >= y0[0]:     # inside the first instant of the stop: constant deceleration
        return float(y0[1]) * math.sqrt(max(s_end - at, 0.0) / (s_end - y0[0]))
    t_hi = float(solb.t[-1])
    t = brentq(lambda tt: solb.sol(tt)[0] - at, 0.0, t_hi, xtol=1e-15, rtol=1e-15)
    return float(solb.sol(t)[1])



def safe_brake_max(payload: float, q0=LIFT_Q0, p: RobotParams = DEFAULT, n: int = 400) -> float:
    """Largest deceleration [m/s^2] of the safe optimal motion's stop (the min-acceleration curve
    back from rest at the guard's segment end, sampled at n points); integration, no toppra."""
    _, _, solb, _, _ = _safe_curves(payload, q0, p)
    pp = p.with_payload(payload)
    q0 = tuple(float(v) for v in q0)
    s, sd = solb.sol(np.linspace(0.0, float(solb.t[-1]), n))
    return float(max(-_accel_bounds(float(a), float(v), q0, pp, "viscous")[0] for a, v in zip(s, sd)
                     if a >= 0.0))
