"""Robust path speed (controller strategy 2): the largest path acceleration the drives can give.

Along a primitive's path every joint effort is, to a good approximation,
affine in the path acceleration the controller commands:

    tau_i(k) = a_i * sdd(k - delay - 1) + b_i(k)                        (1)

a_i = (M q')_i is the path inertia seen by joint i, and b_i collects
gravity, Coriolis/centrifugal (in sd^2) and friction.  The delay is the
controller's exchange delay plus one step: under Jacobi coupling (delay 1) the
reference computed at step k is applied by the plant over [t_k+1, t_k+2] and
its effort is measured at t_k+2.  a_i and b_i
depend on the payload, which the controller does not know, so
:class:`EffortModel` identifies them online from the measured efforts (a
two-state Kalman filter: a drifts slowly, b quickly).

:class:`JointEffortConstraint` turns a joint's model into the interval of
sdd that keeps its predicted effort within RHO * tau_max; while the drive is
saturated anyway (its measured effort is clipped, so the demand is not
observable) it asks sdd to back off instead.  :class:`RobustPathSpeed`
intersects the three joints' intervals and follows the joystick's path speed
as closely as the intersection allows, with rate limits that keep the
lightly damped drive modes (44-138 Hz, zeta down to 0.15) from ringing into
saturation:

* magnitude growth: |sdd| grows at most GROWTH times per step (from SEED),
  which identifies the models before the first effort can reach a limit;
* relaxation: while a bound is active, sdd moves only ETA of the way to a
  larger bound that is more than one jerk step (below) away: a bound that jumps
  (accelerate to brake, a joint taking over) is approached gently, one that
  moves with the path speed is followed;
* jerk: once the bounds are known, sdd moves at most KAPPA * (hi - lo) per step, and it
  eases off in time to meet the joystick's speed without passing it.

Where the arm model is given (``model`` of :meth:`RobustPathSpeed.step`:
each joint's effort as a_i sdd + b_i at both ends of the payload interval
the controller has identified, from the rigid-body model along the path),
the planner also knows each drive's bound before the efforts show it
(:func:`model_interval`): a joint not yet identified is bounded by it at
every payload of the interval, and the first step may take ``jump`` of it at
once (no seed, growth or jerk limit).  Once identified, a joint's a_i is kept
within the model's range of a over the interval (efforts that lag or overshoot
a fast change of sdd, the drives' modes, identify a wrong a_i) and its bound
within the hull of the model's bounds, widened by ``model_slack`` of the limit.
b_i stays identified, for what the arm model does not know (friction, the
drives' dynamics, tracking errors).
Nothing here knows a mass or an inertia beyond what ``model`` gives: it uses
the efforts and saturation flags the plant measures, and what it learns from them.  When no bound is
active the joystick sets the path speed exactly, as in the nominal strategy.

Path units: s in m (Move, Lift) or rad (Slide); sdd in m/s^2 or rad/s^2.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

from ..robot.state import Field, Stateful
from .prediction import JACOBI_DELAY, MAX_DELAY


@dataclass(frozen=True)
class RobustTuning:
    """Tuning of the robust strategy (dimensionless unless noted).  One set for every payload."""

    rho: float = 0.995          #: fraction of each effort limit the planner aims at
    eta: float = 0.4            #: relaxation towards a larger bound, per step
    kappa: float = 0.04         #: largest change of sdd per step, as a fraction of (hi - lo)
    seed: float = 0.5           #: |sdd| allowed from rest [path unit / s^2]
    growth: float = 3.0         #: largest growth of |sdd| per step
    backoff: float = 0.1        #: relative back-off of sdd per step while a drive saturates
    ident_eps: float = 0.01     #: effort change (fraction of tau_max) that identifies a_i
    confidence: float = 0.2     #: relative standard deviation of a_i trusted while saturated
    a_min: float = 1e-4         #: |a_i| (fraction of tau_max per unit sdd) below which joint i has no bound
    q_a: float = 0.01           #: random walk of a_i per step, relative to |a_i|
    q_b: float = 0.01           #: random walk of b_i per step, relative to tau_max
    r: float = 0.003            #: effort measurement noise, relative to tau_max
    k_normal: float = 25.0      #: gain on the pose error across the path after a saturation [1/s]
    jump: float = 0.8           #: share of the arm model's bound the first step may take at once
    model_slack: float = 0.0    #: how far an identified bound may pass the model's (fraction of tau_max)
    dwell: float = 0.02         #: time [s] a new limiting joint must persist before ``lead`` shows it
    tie: float = 0.05           #: ``lead`` keeps its joint while that joint's bound is this close (relative)


DEFAULT_TUNING = RobustTuning()


class EffortModel(Stateful):
    """Kalman filter for tau = a * x + b (x: commanded sdd two steps earlier).

    a and b are random walks with standard deviations q_a |a| and q_b tau_max
    per step; the measurement noise is r tau_max [N.m or N].
    """

    #: the estimates, their covariance [[p00, p01], [p10, p11]] and the number of updates
    STATE = (Field("a"), Field("b"), Field("p", float, 4), Field("n", int))

    def __init__(self, tau_max: float, tuning: RobustTuning = DEFAULT_TUNING):
        self.tau_max = float(tau_max)
        self.t = tuning
        # the variances that depend only on the tuning and the limit
        self._q_b2 = (tuning.q_b * self.tau_max) ** 2
        self._r2 = (tuning.r * self.tau_max) ** 2
        self.reset()

    def reset(self) -> None:
        self.a = 0.0
        self.b = 0.0
        self.p = (1e12, 0.0, 0.0, 1e12)     # covariance [[p00, p01], [p10, p11]]
        self.n = 0

    def update(self, x: float, tau: float) -> None:
        p00, p01, p10, p11 = self.p
        if self.n:
            p00 += (self.t.q_a * self.a) ** 2 + 1e-12
            p11 += self._q_b2
        px0 = p00 * x + p01
        px1 = p10 * x + p11
        den = self._r2 + x * px0 + px1
        k0, k1 = px0 / den, px1 / den
        err = tau - (self.a * x + self.b)
        self.a += k0 * err
        self.b += k1 * err
        r0 = x * p00 + p10
        r1 = x * p01 + p11
        self.p = (p00 - k0 * r0, p01 - k0 * r1, p10 - k1 * r0, p11 - k1 * r1)
        self.n += 1

    def a_std(self) -> float:
        """Standard deviation of the estimate of a."""
        return math.sqrt(max(self.p[0], 0.0))


#: An arm model's prediction of one joint's effort, a sdd + b, at each end of the payload interval:
#: ((a, b), ...) [effort per path unit / s^2, effort].
EffortPrediction = Sequence[tuple[float, float]]


def model_interval(pred: EffortPrediction, limit: float, a_min: float,
                   outer: bool = False) -> tuple[float, float]:
    """(lo, hi): the sdd that keeps a sdd + b within +-limit for every (a, b) of ``pred``, or
    with ``outer`` for some of them (the hull of their intervals); a pair with |a| < a_min
    bounds nothing (efforts in the units of ``limit``).

    With a and b affine in the payload each end of a payload's interval is monotone in the
    payload, so the intersection over the payload interval's two ends holds at every payload
    in it, and the hull contains the interval of every payload in it.
    """
    lo, hi = (math.inf, -math.inf) if outer else (-math.inf, math.inf)
    for a, b in pred:
        if abs(a) < a_min:
            if outer:
                return -math.inf, math.inf
            continue
        l, u = (-limit - b) / a, (limit - b) / a
        if a < 0:
            l, u = u, l
        # min and max written out with the builtins' picks (a tie or a NaN keeps lo or hi)
        if outer:
            if l < lo:
                lo = l
            if u > hi:
                hi = u
        else:
            if l > lo:
                lo = l
            if u < hi:
                hi = u
    return lo, hi


class JointEffortConstraint(Stateful):
    """|tau_i| <= rho tau_max_i on one joint, as an interval of the next sdd."""

    #: the effort model and the range of sdd it has seen
    STATE = (Field("model", EffortModel), Field("x_min"), Field("x_max"))

    def __init__(self, tau_max: float, tuning: RobustTuning = DEFAULT_TUNING):
        self.tau_max = float(tau_max)
        self.t = tuning
        self.model = EffortModel(tau_max, tuning)
        # the effort levels that depend only on the tuning and the limit [N.m or N]
        self._ident_tau = tuning.ident_eps * self.tau_max
        self._a_min_tau = tuning.a_min * self.tau_max
        self._rho_tau = tuning.rho * self.tau_max
        self._outer_tau = self._rho_tau + tuning.model_slack * self.tau_max    # the hull's limit
        self.reset()

    def reset(self) -> None:
        self.model.reset()
        self.x_min = self.x_max = 0.0

    def observe(self, x: float, tau: float, sat: bool) -> None:
        """Learn from the effort tau measured for the sdd x commanded two steps earlier."""
        if sat:          # clipped: the effort demanded is not observable
            return
        if self.model.n == 0:
            self.x_min = self.x_max = x
        else:
            self.x_min, self.x_max = min(self.x_min, x), max(self.x_max, x)
        self.model.update(x, tau)

    def identified(self) -> bool:
        """Whether a has been seen to move the effort by ident_eps of its limit."""
        m = self.model
        return m.n >= 3 and abs(m.a) * (self.x_max - self.x_min) >= self._ident_tau

    def interval(self, x: float, tau: float, sat: bool,
                 pred: EffortPrediction | None = None) -> tuple[float, float]:
        """(lo, hi) of the next sdd; x is the sdd whose effort tau is; ``pred`` the arm model's
        prediction of this joint's effort, if known (see the module docstring)."""
        a = self.model.a
        if pred is None or sat:
            return self._interval(x, tau, sat, a)
        if not self.identified():
            return model_interval(pred, self._rho_tau, self._a_min_tau)
        # a is the path inertia M dq/ds, which the arm model knows within the payload interval:
        # an effort that lags or overshoots a fast change of sdd (the drives' modes) makes the
        # identified a too small or too large, so the model's range keeps it; b stays identified
        # (friction, tracking errors)
        a_pred = [p[0] for p in pred]
        lo, hi = self._interval(x, tau, False, min(max(a, min(a_pred)), max(a_pred)))
        ml, mu = model_interval(pred, self._outer_tau, self._a_min_tau, outer=True)
        return max(lo, ml), min(hi, mu)

    def _interval(self, x: float, tau: float, sat: bool, a: float) -> tuple[float, float]:
        """(lo, hi) of the next sdd from the identified model, with path inertia a."""
        t, m = self.t, self.model
        if sat:
            sg = 1.0 if tau > 0 else -1.0
            a = m.a
            trusted = (self.identified() and abs(a) > self._a_min_tau
                       and m.a_std() < t.confidence * abs(a) and sg * a * x > 0)
            if trusted:      # step back along the model's direction
                bound = x - sg * math.copysign(1.0, a) * t.backoff * max(abs(x), t.seed)
                return (-math.inf, bound) if sg * a > 0 else (bound, math.inf)
            # no trusted model: shrink |sdd| towards 0
            if x > 0:
                return -math.inf, 0.5 * x
            if x < 0:
                return 0.5 * x, math.inf
            return -math.inf, math.inf
        if not self.identified() or abs(a) < self._a_min_tau:
            return -math.inf, math.inf
        b = tau - a * x
        # -(rho tm) is (-rho) tm exactly: a sign flip rounds nothing
        lo, hi = (-self._rho_tau - b) / a, (self._rho_tau - b) / a
        return (hi, lo) if a < 0 else (lo, hi)


class RobustPathSpeed(Stateful):
    """Path acceleration for the joystick's path speed within every drive's effort limit.

    Args:
        tau_max: effort limits of the three drives [N.m, N, N.m] (Table 3).
        tuning: see :class:`RobustTuning`.
        delay: the controller's exchange delay [steps] (:mod:`wallmo.control.prediction`): the
            efforts measured now are those of the sdd commanded delay + 1 steps ago.

    After :meth:`step`: ``free`` (the joystick's path speed was followed
    exactly), ``lead`` (0 the joystick sets the path speed, 1-3 the joint
    whose effort bound is active, shown once it has persisted ``dwell``
    seconds) and ``recovering`` (a drive has saturated since the
    primitive started: the controller then corrects the pose error across
    the path with ``tuning.k_normal``).
    """

    STATE = (Field("joints", JointEffortConstraint, 3), Field("sdd", float, MAX_DELAY + 1),
             Field("limit", int),
             Field("lead", int), Field("_candidate", int), Field("_held"), Field("recovering", bool))

    def __init__(self, tau_max: Sequence[float], tuning: RobustTuning = DEFAULT_TUNING,
                 delay: int = JACOBI_DELAY):
        self.t = tuning
        self.delay = delay
        self.joints = [JointEffortConstraint(tm, tuning) for tm in tau_max]
        self.reset()

    def reset(self) -> None:
        """A new primitive: forget the models."""
        for j in self.joints:
            j.reset()
        self.sdd = (0.0,) * (MAX_DELAY + 1)     # commanded sdd, one step ago first
        self.limit = 0               # the joint whose bound is active (0: none)
        self.lead = 0
        self._candidate, self._held = 0, 0.0
        self.recovering = False
        self.free = True

    def step(self, sd_joy: float, sd: float, tau: Sequence[float], sat: Sequence[bool],
             h: float, model: Sequence[EffortPrediction] | None = None) -> float:
        """The sdd for the next step [path unit / s^2].

        sd_joy: the joystick's path speed, sd: the path speed commanded last
        step, tau and sat: the drives' measured efforts and saturation flags,
        model: the arm model's prediction of each joint's effort at sd (see the
        module docstring), or None where it is not known.
        """
        t = self.t
        x = self.sdd[self.delay]     # the sdd whose efforts are measured now
        lo, hi, who_lo, who_hi = -math.inf, math.inf, 0, 0
        bounds = []
        saturated = False
        i = 0
        for j in self.joints:
            ti, si = tau[i], bool(sat[i])
            j.observe(x, ti, si)
            l, u = j.interval(x, ti, si, None if model is None else model[i])
            i += 1
            bounds.append((l, u))
            if l > lo:
                lo, who_lo = l, i
            if u < hi:
                hi, who_hi = u, i
            saturated = saturated or si
        if saturated:
            self.recovering = True
        start = model is not None and t.jump > 0.0 and not any(j.identified() for j in self.joints)
        want = (sd_joy - sd) / h
        sdd, limit = want, 0
        if lo <= hi:
            if sdd > hi:
                sdd, limit = hi, who_hi
            elif sdd < lo:
                sdd, limit = lo, who_lo
        else:                        # no sdd satisfies every joint: split the difference
            sdd, limit = 0.5 * (lo + hi), who_hi
        prev = self.sdd[0]
        known = lo <= hi and math.isfinite(lo) and math.isfinite(hi)
        j = t.kappa * (hi - lo) if known else 0.0
        if limit and abs(sdd) > abs(prev) and sdd * prev > 0:
            step = sdd - prev
            sdd = prev + (step if abs(step) <= j else t.eta * step)
        if known:
            sdd = min(max(sdd, prev - j), prev + j)
            # approach the joystick's speed without passing it: at most the sdd from which the
            # jerk limit can still bring sdd to 0 within the remaining speed gap
            gap = sd_joy - sd
            if sdd * gap > 0:
                reach = math.sqrt(2.0 * j * abs(gap) / h)
                if abs(sdd) > reach:
                    sdd = math.copysign(reach, gap)
            # never past the joystick's speed (unless an effort bound demands it)
            sdd = min(sdd, gap / h) if gap >= 0 else max(sdd, gap / h)
            sdd = min(max(sdd, lo), hi)
        cap = max(t.seed, t.growth * abs(prev))
        sdd = min(max(sdd, -cap), cap)
        if start and not saturated and lo <= 0.0 <= hi and prev * want >= 0.0:
            # the arm model knows the bound before any effort shows it: step to ``jump`` of it at
            # once (never past the joystick's speed; not to reverse sdd, which would step the
            # efforts by more than the bound)
            first = t.jump * (hi if want > 0 else lo)
            if math.isfinite(first) and abs(first) > abs(sdd):
                sdd = min(first, want) if want > 0 else max(first, want)
        self.limit = limit
        self.sdd = (sdd,) + self.sdd[:-1]
        self.free = sdd == want
        if limit and self.lead and limit != self.lead:
            # two joints bound sdd almost equally: keep showing the one already shown
            side = 1 if limit == who_hi and sdd >= hi - abs(hi) * 1e-12 else 0
            tight = hi if side else lo
            mine = bounds[self.lead - 1][side]
            if math.isfinite(tight) and abs(mine - tight) <= t.tie * max(abs(tight), t.seed):
                limit = self.lead
        self._show(limit, h)
        return sdd

    def _show(self, limit: int, h: float) -> None:
        """``lead`` follows the limiting joint once it has persisted ``dwell`` seconds (this
        period of h [s] included)."""
        if limit == self.lead:
            self._candidate, self._held = limit, 0.0
            return
        if limit != self._candidate:
            self._candidate, self._held = limit, 0.0
        self._held += h
        if self._held >= self.t.dwell * (1.0 - 1e-9):
            self.lead, self._held = limit, 0.0
