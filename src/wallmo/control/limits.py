"""Joint-limit guard: the path parameter stops at the edge of the safe workspace.

The paper lists Table 3's joint ranges but gives no mechanism that keeps the
arm inside them.  This module gives one, as pure functions that the
controller applies once per control period to its proposed path step:

* The **safe workspace** is where every joint is at least :data:`MARGIN` from
  its Table 3 limit and every drive holds the panel against gravity with at
  most :data:`LOAD_MAX` of its torque limit, at either end of
  :data:`~wallmo.robot.params.PAYLOAD_RANGE` (the controller does not know the
  payload; gravity is affine in it, so the ends are the worst cases).
  Outside it the arm could not be stopped before an end stop, or would sag
  into one.
* For a primitive started at x_e0, the path segment [s_lo, s_hi] around
  s = 0 that stays allowed is its **boundary** (:func:`path_interval`; a
  pure function of the primitive and x_e0, cached).  "Allowed" means no
  bound is worse than at s = 0, so a start pose that already violates a
  bound (say, inside the margin) may move any way that does not make that
  bound worse: motion back is always free.
* :func:`guard_path` keeps s inside the segment and caps the path speed so
  that the reference can stop at its end with a deceleration the drives can
  give (:func:`path_brake`: :data:`BRAKE_SHARE` of the effort each drive has
  left after gravity and the velocity terms, at the worse end of the payload
  interval ``payloads``), and so that each *measured* joint can still stop
  short of its limit: an arm running ahead of its reference brakes too.  A
  limited step is led by the guard (``lead = 0``), so the paper's leader is
  never asked for the stick's speed past the boundary.
* ``payloads`` [kg] is PAYLOAD_RANGE unless the caller knows better, e.g.
  the interval the controller identified from the drives' holding efforts
  at rest (:mod:`wallmo.control.payload`; at 40 kg that gives 40.6 m/s^2 along the
  paper's Lift instead of the whole range's 19.9), as the robust strategy
  passes it.  The safe workspace itself (the segment) stays defined at the
  whole range's worse end.
* ``rise`` [s] leaves room for a brake that builds up from zero to the budget
  over that time (:func:`stop_speed`): a path whose acceleration cannot turn
  round within a step (the robust planner's jerk limit) then meets the cap
  early enough to brake as it can, instead of being clipped at the full budget
  by a guard without rise.
* ``shares`` replaces BRAKE_SHARE per drive, for a caller that measures how
  well the model explains each drive's effort (the robust strategy).

Mode 0 needs no guard of its own: it holds a pose latched from a measured,
in-range state.  The operational-space correction only pulls the arm back
towards its reference, which this guard keeps inside the workspace.

Units: q (rad, m, rad); s in m (Move, Lift) or rad (Slide); s_dot per s.
"""
from __future__ import annotations

import math
from functools import lru_cache
from typing import Sequence

from ..robot.dynamics import arm_model
from ..robot.kinematics import inverse, solve_jacobian
from ..robot.params import DEFAULT, PAYLOAD_RANGE, RobotParams

#: Distance the reference keeps from Table 3's limits [rad, m, rad].  It covers
#: the overshoot of the measured joints past their reference (tracking lag,
#: coupling, braking at the torque limit); measured in tests/unit/test_invariants.py.
MARGIN = (0.03, 0.02, 0.03)
#: Largest gravity load of a drive in the safe workspace, as a share of its
#: torque limit, at the worse end of PAYLOAD_RANGE.
LOAD_MAX = 0.85
#: Share of a drive's torque left after gravity that the guard budgets for
#: braking (the rest covers the coupling between the joints and friction).
BRAKE_SHARE = 0.8
#: Search step along the path for the segment's ends [m or rad], and how far
#: the search goes at most; crossings are then bisected to BOUNDARY_TOL.
SEARCH_STEP = 0.005
SEARCH_EXTENT = 4.0
BOUNDARY_TOL = 1e-9


@lru_cache(maxsize=64)
def _payload_models(p: RobotParams, payloads: tuple[float, float] = PAYLOAD_RANGE):
    """arm_model of ``p`` at both ends of the payload interval ``payloads`` [kg]."""
    return tuple(arm_model(p.with_payload(m)) for m in payloads)


def gravity_load(q: Sequence[float], p: RobotParams = DEFAULT) -> tuple[float, float, float]:
    """Each drive's gravity effort at q as a share of its limit, at the worse payload end."""
    out = [0.0, 0.0, 0.0]
    for model in _payload_models(p):
        g = model.gravity(q[0], q[1], q[2])
        for i in range(3):
            out[i] = max(out[i], abs(g[i]) / p.tau_max[i])
    return (out[0], out[1], out[2])


def violations(q: Sequence[float], p: RobotParams = DEFAULT) -> tuple[float, ...]:
    """Signed excesses of the workspace bounds at joints q (each <= 0 inside).

    Three lower-range terms and three upper-range terms [rad, m, rad], then
    three gravity-load terms (share of the torque limit).
    """
    load = gravity_load(q, p)
    return (tuple(p.q_min[i] + MARGIN[i] - q[i] for i in range(3))
            + tuple(q[i] - p.q_max[i] + MARGIN[i] for i in range(3))
            + tuple(load[i] - LOAD_MAX for i in range(3)))


def inside(q: Sequence[float], p: RobotParams = DEFAULT) -> bool:
    """Whether joints q are in the safe workspace."""
    return all(v <= 0.0 for v in violations(q, p))


def no_worse(v: Sequence[float], v_ref: Sequence[float], tol: float = 1e-12) -> bool:
    """Whether bound excesses ``v`` are allowed against ``v_ref``: every bound holds,
    or is violated no more than in ``v_ref``."""
    return all(a <= max(0.0, b) + tol for a, b in zip(v, v_ref))


def _joints(prim, s: float, xe0, p: RobotParams):
    """Joints on the path at s, or None where the pose is unreachable."""
    try:
        return inverse(prim.pose(s, xe0, p), p, check_limits=False)
    except ValueError:
        return None


@lru_cache(maxsize=256)
def path_interval(prim, xe0: tuple, p: RobotParams = DEFAULT) -> tuple[float, float]:
    """(s_lo, s_hi): the allowed segment of primitive ``prim`` from x_e0 around s = 0.

    Searched outwards in steps of SEARCH_STEP (at most SEARCH_EXTENT), each end
    bisected to BOUNDARY_TOL.  s = 0 itself is always allowed.
    """
    q0 = _joints(prim, 0.0, xe0, p)
    if q0 is None:
        return 0.0, 0.0
    v0 = violations(q0, p)

    def ok(s: float) -> bool:
        q = _joints(prim, s, xe0, p)
        return q is not None and no_worse(violations(q, p), v0)

    ends = []
    for direction in (-1.0, 1.0):
        good, bad = 0.0, None
        n = int(round(SEARCH_EXTENT / SEARCH_STEP))
        for k in range(1, n + 1):
            s = direction * k * SEARCH_STEP
            if not ok(s):
                bad = s
                break
            good = s
        if bad is not None:
            while abs(bad - good) > BOUNDARY_TOL:
                mid = 0.5 * (good + bad)
                good, bad = (mid, bad) if ok(mid) else (good, mid)
        ends.append(good)
    return ends[0], ends[1]


#: Half-width of the central difference that gives d^2q/ds^2 along the path [m or rad].
_EPS = 1e-6


def _brake_terms(prim, s: float, xe0, p: RobotParams, models) -> tuple[tuple, tuple | None]:
    """(dq/ds, the braking terms) at s: per payload model and drive, (M r, M r' + V(q, r), g,
    effort limit) of path_brake's budget; the terms are None where the path is unreachable.

    The speed and the direction only scale and sign these, so one evaluation serves every
    speed and direction asked at s.
    """
    q = _joints(prim, s, xe0, p)
    if q is None:
        return (0.0, 0.0, 0.0), None
    r = solve_jacobian(q, prim.tangent(s, xe0, p), p)
    qa, qb = _joints(prim, s - _EPS, xe0, p), _joints(prim, s + _EPS, xe0, p)
    if qa is None or qb is None:
        return r, None
    ra = solve_jacobian(qa, prim.tangent(s - _EPS, xe0, p), p)
    rb = solve_jacobian(qb, prim.tangent(s + _EPS, xe0, p), p)
    two_eps = 2 * _EPS
    r0, r1, r2 = r
    d0, d1, d2 = (rb[0] - ra[0]) / two_eps, (rb[1] - ra[1]) / two_eps, (rb[2] - ra[2]) / two_eps
    q0, q1, q2 = q
    s3, c3 = math.sin(q2), math.cos(q2)
    tau_max = p.tau_max
    terms = []
    for model in models:
        m11, m12, m13, m22, m23, m33 = model.mass(q1, s3, c3)
        g = model.gravity(q0, q1, q2)
        vg = model.bias(q0, q1, q2, s3, c3, r0, r1, r2, False)   # V(q, r) + g
        # the sums start at 0.0 as sum() does, so that every bit (the sign of a zero too) is the
        # plain formula's
        for i, (a, b, c) in enumerate(((m11, m12, m13), (m12, m22, m23), (m13, m23, m33))):
            mr = 0.0 + a * r0 + b * r1 + c * r2
            mdr = 0.0 + a * d0 + b * d1 + c * d2
            terms.append((mr, mdr + vg[i] - g[i], g[i], tau_max[i]))
    return r, tuple(terms)


def _brake(terms, sd2: float, direction: float, shares: Sequence[float] | None = None) -> float:
    """path_brake's deceleration from its terms at s_dot^2 = sd2, braking in ``direction``;
    ``shares``: each drive's share of what it has left (BRAKE_SHARE for every drive if None)."""
    best = math.inf
    i = 0
    for mr, a_v, g, tau_max in terms:
        share = BRAKE_SHARE if shares is None else shares[i % 3]
        i += 1
        k = -direction * mr                     # effort per unit of braking
        if abs(k) < 1e-12:
            continue
        e = a_v * sd2 + g                       # effort at zero path acceleration
        left = tau_max - (e if k > 0 else -e)
        best = min(best, max(0.0, share * left / abs(k)))
    return best


def path_brake(prim, s: float, s_dot: float, xe0, direction: float, p: RobotParams = DEFAULT,
               *, payloads: tuple[float, float] = PAYLOAD_RANGE) -> tuple[float, tuple]:
    """(deceleration of s the drives can give [per s^2], dq/ds) at s, moving at |s_dot| in ``direction``.

    Along the path q(s): tau = M r s_dd + (M r' + V(q, r)) s_dot^2 + g, r = dq/ds
    (friction, which helps braking, is left out).  Braking is s_dd = -direction a;
    each drive may spend BRAKE_SHARE of the effort it has left after the
    velocity and gravity terms, at either end of ``payloads`` [kg].
    """
    r, terms = _brake_terms(prim, s, xe0, p, _payload_models(p, tuple(payloads)))
    if terms is None:
        return 0.0, r
    return _brake(terms, s_dot * s_dot, direction), r


@lru_cache(maxsize=512)
def _end_brake(prim, s_end: float, xe0: tuple, direction: float, p: RobotParams,
               *, payloads: tuple[float, float] = PAYLOAD_RANGE) -> float:
    return path_brake(prim, s_end, 0.0, xe0, direction, p, payloads=payloads)[0]


#: Width of the path cells over which the guard bounds its braking terms [m or rad] (see
#: _GuardedPrimitive.can_bind), and the margins of those bounds: each bound is the larger end
#: value plus the change across the cell, times CELL_GROWTH, plus CELL_SLACK of the scale (the
#: effort limit for efforts, the largest value of the kind at the cell's ends otherwise).
CELL = 0.02
CELL_GROWTH = 1.1
CELL_SLACK = 0.01


class _GuardedPrimitive:
    """What the guard needs of one primitive from one start pose, kept while it runs: the
    segment, the deceleration at its ends, the braking terms at the last s asked for (the
    robust strategy guards twice from the same s in a period), and bounds of those terms over
    cells of the segment, which tell when the guard cannot bind (:meth:`can_bind`)."""

    __slots__ = ("prim", "xe0", "p", "payloads", "models", "s_lo", "s_hi", "end_brake",
                 "s_last", "terms_last", "cells", "ends", "room_lo", "room_hi", "end_terms")

    def __init__(self, prim, xe0: tuple, p: RobotParams, payloads: tuple[float, float]):
        self.prim, self.xe0, self.p, self.payloads = prim, xe0, p, payloads
        self.models = _payload_models(p, payloads)
        self.s_lo, self.s_hi = path_interval(prim, xe0, p)
        self.end_brake = {d: _end_brake(prim, self.s_hi if d > 0 else self.s_lo, xe0, d, p,
                                        payloads=payloads) for d in (-1.0, 1.0)}
        self.s_last = None
        self.terms_last = None
        self.cells: dict[int, tuple | None] = {}
        self.ends: dict[int, tuple] = {}
        self.end_terms: dict[float, tuple | None] = {}
        # a measured joint's room to the nearer of its two limits is room_lo or room_hi less q
        self.room_lo = tuple(p.q_min[i] + MARGIN[i] for i in range(3))
        self.room_hi = tuple(p.q_max[i] - MARGIN[i] for i in range(3))

    def end_decel(self, direction: float, shares: Sequence[float] | None = None) -> float:
        """The deceleration at rest at the segment's end in ``direction``: end_brake, or with each
        drive's share of what it has left given."""
        if shares is None:
            return self.end_brake[direction]
        if direction not in self.end_terms:
            s_end = self.s_hi if direction > 0 else self.s_lo
            self.end_terms[direction] = _brake_terms(self.prim, s_end, self.xe0, self.p, self.models)[1]
        terms = self.end_terms[direction]
        return 0.0 if terms is None else _brake(terms, 0.0, direction, shares)

    def terms(self, s: float):
        """(dq/ds, braking terms) at s (see _brake_terms)."""
        if s != self.s_last:
            self.terms_last = _brake_terms(self.prim, s, self.xe0, self.p, self.models)
            self.s_last = s
        return self.terms_last

    def _end(self, k: int) -> tuple:
        """(dq/ds, braking terms) at the k-th cell boundary."""
        hit = self.ends.get(k)
        if hit is None:
            s = min(self.s_lo + k * CELL, self.s_hi)
            hit = self.ends[k] = _brake_terms(self.prim, s, self.xe0, self.p, self.models)
        return hit

    def _cell(self, k: int) -> tuple | None:
        """Bounds over cell k, from the terms at its two ends: ((tau_max - |g|, |A|, |M r|) per
        payload end and drive, |dq/ds| per joint), or None where an end has no terms."""
        if k in self.cells:
            return self.cells[k]
        (ra, ta), (rb, tb) = self._end(k), self._end(k + 1)
        bound = None
        if ta is not None and tb is not None:
            def over(a: float, b: float, scale: float) -> float:
                return CELL_GROWTH * (max(abs(a), abs(b)) + abs(b - a)) + CELL_SLACK * scale

            k_scale = max(max(abs(x[0]) for x in ta), max(abs(x[0]) for x in tb))
            r_scale = max(max(abs(x) for x in ra), max(abs(x) for x in rb))
            drives = tuple((tau - over(ga, gb, tau), over(aa, ab, tau), over(ka, kb, k_scale))
                           for (ka, aa, ga, tau), (kb, ab, gb, _) in zip(ta, tb))
            bound = (drives, tuple(over(ra[i], rb[i], r_scale) for i in range(3)))
        self.cells[k] = bound
        return bound

    def can_bind(self, s_prev: float, s: float, s_dot: float, ds: float, s_dot_stick: float,
                 direction: float, room: float, h: float, q, rise: float = 0.0,
                 shares: Sequence[float] | None = None) -> bool:
        """False when guard_path surely returns the proposed step unchanged, from bounds alone.

        Each drive's budget is at least its share (BRAKE_SHARE, or ``shares``) of
        (tau_max - |g| - |A| v^2) / |M r| (guard_path's budget, every term at its worst), and a lower bound of the deceleration
        gives a lower bound of the cap (stop_speed grows with it).  The terms are bounded over
        the cell of s_prev from their values at the cell's ends; near the segment's ends, where
        the terms may be missing, and whenever the bound is not clear by a margin, this says True
        and guard_path computes the cap itself.
        """
        if not (self.s_lo + 2 * _EPS <= s_prev <= self.s_hi - 2 * _EPS and self.s_lo <= s <= self.s_hi
                and room > 0.0):
            return True
        cell = self._cell(int((s_prev - self.s_lo) // CELL))
        if cell is None:
            return True
        drives, rates = cell
        v = max(abs(s_dot), abs(s_dot_stick), abs(ds) / h)
        v2 = v * v
        a = self.end_decel(direction, shares)
        i = 0
        for free, a_v, k in drives:
            share = BRAKE_SHARE if shares is None else shares[i % 3]
            i += 1
            left = free - a_v * v2
            if left <= 0.0:
                return True
            a = min(a, share * left / k)
        if not a > 0.0:
            return True
        # the cap is at least v when the distance to stop from v, v^2 / (2 a) + v (h + rise) / 2
        # (see stop_speed), fits into each room; v a little above the speed, clear of any rounding
        v = max(abs(s_dot), abs(ds) / h, abs(s_dot_stick) if s_dot_stick * direction > 0 else 0.0)
        v *= 1.0 + 1e-6
        stop = v * v / (2.0 * a) + 0.5 * v * (h + rise)
        if stop > room:
            return True
        for i in range(3):
            if rates[i] > 0.0:          # (a joint that does not move along the path has no cap)
                if stop * rates[i] > min(self.room_hi[i] - q[i], q[i] - self.room_lo[i]):
                    return True
        return False


#: The guarded primitives by (primitive, start pose, parameters, payloads); a few at a time.
_GUARDED: dict[tuple, _GuardedPrimitive] = {}
_GUARDED_MAX = 64
_LAST: list = [None]


def _guarded(prim, xe0, p: RobotParams, payloads) -> _GuardedPrimitive:
    """The guarded primitive of (prim, start pose xe0, p, payloads): the last one asked for
    (a primitive is guarded step after step), else one from the table or a new one."""
    g = _LAST[0]
    if (g is not None and g.prim is prim and g.p is p and type(xe0) is tuple and g.xe0 == xe0
            and type(payloads) is tuple and g.payloads == payloads):
        return g
    xe0 = (float(xe0[0]), float(xe0[1]), float(xe0[2]))
    payloads = (float(payloads[0]), float(payloads[1]))
    key = (prim, xe0, p, payloads)
    g = _GUARDED.get(key)
    if g is None:
        if len(_GUARDED) >= _GUARDED_MAX:
            _GUARDED.clear()
        g = _GUARDED[key] = _GuardedPrimitive(prim, xe0, p, payloads)
    _LAST[0] = g
    return g


def path_effort_terms(prim, xe0, s: float, p: RobotParams = DEFAULT,
                      payloads: tuple[float, float] = PAYLOAD_RANGE) -> tuple | None:
    """The path dynamics' terms at s, per end of ``payloads`` [kg] and drive:
    (M r, M r' + V(q, r), g, effort limit) with r = dq/ds, so that a drive's effort along the
    path is M r s_dd + (M r' + V) s_dot^2 + g (friction left out); None where the path is
    unreachable.  The guard's own terms at s, kept for its use in the same period."""
    return _guarded(prim, xe0, p, payloads).terms(s)[1]


def stop_speed(a: float, room: float, h: float) -> float:
    """Largest speed from which steps of h, slowing by a h each, stop within ``room``.

    The discrete stopping distance from speed v is v^2 / (2 a) + v h / 2, so
    v = sqrt((a h / 2)^2 + 2 a room) - a h / 2; a path that keeps to it slows by
    exactly a h per step and comes to rest at the end of its room.

    A brake that builds up from zero to a over a time r, at a constant rate, and is held
    then, stops from v in v^2 / (2 a) + v r / 2 (for v >= a r; below, in v sqrt(v r / a),
    which is less): stop_speed(a, room, h + r) is the largest speed from which such a brake,
    taken in steps of h, still stops within ``room``.
    """
    if room <= 0.0 or a <= 0.0:
        return 0.0
    half = 0.5 * a * h
    return math.sqrt(half * half + 2.0 * a * room) - half


def measured_cap(q: Sequence[float], rates: Sequence[float], direction: float, a_s: float,
                 h: float, p: RobotParams = DEFAULT) -> float:
    """Largest |s_dot| at which each joint, from its *measured* position q, can still stop
    MARGIN short of the limit it moves towards, braking at a_s along the path (rates = dq/ds;
    the joint's room is taken along the path at its current rate; h as in stop_speed)."""
    cap = math.inf
    for i in range(3):
        v = direction * rates[i]
        if abs(v) <= 1e-12:
            continue
        room = (p.q_max[i] - MARGIN[i] - q[i]) if v > 0 else (q[i] - p.q_min[i] - MARGIN[i])
        cap = min(cap, stop_speed(a_s, room / abs(v), h))
    return cap


def guard_path(prim, *, s_prev: float, lead: int, s: float, s_dot: float, xe0, h: float,
               q: Sequence[float], p: RobotParams = DEFAULT,
               s_dot_stick: float = 0.0, payloads: tuple[float, float] = PAYLOAD_RANGE,
               rise: float = 0.0, shares: Sequence[float] | None = None) -> tuple[int, float, float]:
    """The controller's proposed step (lead, s, s_dot) from s_prev, kept in the safe workspace.

    ``xe0`` is the primitive's latched start pose, ``h`` the control period [s],
    ``q`` the measured joints.  ``s_dot_stick`` is the path speed the stick asks
    for when the strategy commands a leading joint at that speed (the paper's
    law), else 0.  ``payloads`` [kg] is the payload interval the braking budget
    is taken at (its worse end).  ``rise`` [s]: the cap leaves room for a brake that builds
    up from zero to the budget over ``rise`` (see stop_speed), for a path whose acceleration
    cannot turn round within a step; 0 caps for a full brake from the next step.  ``shares``:
    each drive's share of what it has left budgeted for braking (BRAKE_SHARE if None).  Returns the step unchanged when it is safe; otherwise lead
    is 0 and the guard sets the path: from s_prev at the capped speed (see the
    module docstring; no faster than the stick, or than the proposal when
    s_dot_stick is 0), s inside path_interval.  A joint may lead only while the
    stick's speed is within the cap, so once braking the guard keeps the path
    until the stick asks for less.
    """
    ds = s - s_prev
    asked = s_dot_stick if s_dot_stick != 0.0 else (s_dot if s_dot != 0.0 else ds / h)
    if asked == 0.0 and ds == 0.0:
        return lead, s, s_dot
    # the way the path actually goes (a leading joint may take it against the stick)
    direction = 1.0 if (ds if ds != 0.0 else asked) > 0 else -1.0
    if asked * direction < 0:
        asked = ds / h
    guarded = _guarded(prim, xe0, p, payloads)
    s_lo, s_hi = guarded.s_lo, guarded.s_hi
    s_end = s_hi if direction > 0 else s_lo
    room = max(0.0, direction * (s_end - s_prev))
    if not guarded.can_bind(s_prev, s, s_dot, ds, s_dot_stick, direction, room, h, q, rise, shares):
        return lead, s, s_dot
    # Each drive's budget is linear in s_dot^2, so over the speeds up to v its worst is at
    # s_dot = 0 or v.  v is the fastest speed asked for, but no more than the cap at rest:
    # a capped step then does not depend on what was asked.
    rates, terms = guarded.terms(s_prev)
    a_rest = 0.0 if terms is None else _brake(terms, 0.0, direction, shares)
    a_rest = min(a_rest, guarded.end_decel(direction, shares))
    v = min(max(abs(s_dot), abs(s_dot_stick), abs(ds) / h), stop_speed(a_rest, room, h))
    a = min(a_rest, 0.0 if terms is None else _brake(terms, v * v, direction, shares))
    h_stop = h + rise
    cap = min(stop_speed(a, room, h_stop), measured_cap(q, rates, direction, a, h_stop, p))
    stick_towards_end = s_dot_stick * direction > 0
    if (abs(s_dot) <= cap and abs(ds) <= cap * h * (1 + 1e-12) and s_lo <= s <= s_hi
            and (abs(s_dot_stick) <= cap or not stick_towards_end)):
        return lead, s, s_dot
    speed = min(cap, abs(asked))
    s_new = min(max(s_prev + direction * speed * h, s_lo), s_hi)
    return 0, s_new, (s_new - s_prev) / h
