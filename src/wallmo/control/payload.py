"""The payload interval identified online from the drives' holding efforts at rest.

The controller is not told the payload (40-130 kg panels, ``PAYLOAD_RANGE``).
At rest a drive's effort is the gravity load of its joint, tau = g(q; m), and
g is affine in the payload m (the mass of link 3 with its glass), so each
drive whose load depends on m measures it:

    m = m_a + (tau_i - g_i(q; m_a)) / k_i,    k_i = dg_i/dm (q)

With a measured effort trusted to EFFORT_TOL of the drive's limit, joint i
admits the payloads with |tau_i - g_i(q; m)| <= EFFORT_TOL tau_max_i + e_i,
e_i a bound on the effort that accelerates a settling arm; the estimate is
the intersection over the joints and ``PAYLOAD_RANGE``, rounded outwards to
ROUND kg.  An empty intersection (the arm is not as the model says: held by
an end stop, pushed, a wrong parameter) is no estimate.

What is measured (:class:`PayloadEstimate`): a sample counts when every
joint's measured speed is below QD_REST in it and in the sample before, no
drive is at its limit and no joint at an end stop.  A slow speed does not
mean no acceleration: an arm that has just stopped still rings in its drive
modes (measured: 25 N.m on joint 1 at 2e-4 rad/s).  So e_i is INERTIA_SLACK
times the effort |M(q)| |qdd| of the largest speed change per step over the
last two steps, with the inertia of the heavier end of the range.  Until the
first such sample, and after a sample that fits no payload, the interval is
the whole ``PAYLOAD_RANGE``.  The latest sample at rest wins, so a new
panel is learnt at the next rest.

Before its first sample the arm counts as at rest, at zero speed: a plant
starts at rest and the controller's first step, whose inputs are the zeros
before the first exchange, holds it there.  So a first sample at rest is
checked against the speed change from zero and identifies the payload at
once, one step before the first motion is planned.  After a motion, two
samples at rest are needed: a single one could be a speed reversal.

Units: q [rad, m, rad], qd [rad/s, m/s, rad/s], tau [N.m, N, N.m], m [kg].
"""
from __future__ import annotations

import math
from functools import lru_cache
from typing import Sequence

from ..robot.dynamics import arm_model
from ..robot.params import DEFAULT, PAYLOAD_RANGE, RobotParams
from ..robot.state import Field, Stateful

#: Accuracy of a drive's measured effort at rest, as a share of its limit.
EFFORT_TOL = 0.02
#: Largest joint speed at which the arm counts as at rest [rad/s, m/s].
QD_REST = 1e-4
#: The interval's ends are rounded outwards to this [kg].
ROUND = 1.0
#: Factor on the inertial effort bound of a settling arm (the measured speed change per step
#: samples an acceleration that rings between the samples).
INERTIA_SLACK = 2.0
#: A joint whose gravity load changes by less than this share of its limit over
#: PAYLOAD_RANGE tells nothing about the payload (e.g. joint 3 with a vertical panel).
SENSITIVITY_MIN = 0.02


class _Identification:
    """What the identification needs of ``p`` that depends on nothing measured: the arm models at
    both ends of PAYLOAD_RANGE and the per-joint constants, so a sample costs scalar arithmetic
    only."""

    def __init__(self, p: RobotParams):
        self.p = p
        light, heavy = (arm_model(p.with_payload(m)) for m in PAYLOAD_RANGE)
        self.gravity_a, self.gravity_b = light.gravity, heavy.gravity
        self.mass_a, self.mass_b = light.mass, heavy.mass
        self.sensitivity = tuple(SENSITIVITY_MIN * t for t in p.tau_max)
        self.q_min, self.q_max = tuple(p.q_min), tuple(p.q_max)

    def interval(self, q: Sequence[float], tau: Sequence[float], tol: float,
                 slack: Sequence[float]) -> tuple[float, float] | None:
        """See :func:`payload_interval`."""
        m_a, m_b = PAYLOAD_RANGE
        tau_max = self.p.tau_max
        ga = self.gravity_a(q[0], q[1], q[2])
        gb = self.gravity_b(q[0], q[1], q[2])
        lo, hi = m_a, m_b
        for i in range(3):
            span = gb[i] - ga[i]
            if abs(span) < self.sensitivity[i]:
                continue
            k = span / (m_b - m_a)                      # effort per kg
            band = tol * tau_max[i] + slack[i]
            rest = tau[i] - ga[i]
            e0, e1 = (rest - band) / k + m_a, (rest + band) / k + m_a
            # min and max of the two ends, and the intersection, as the builtins pick (the first wins a tie)
            low = e1 if e1 < e0 else e0
            high = e1 if e1 > e0 else e0
            lo = low if low > lo else lo
            hi = high if high < hi else hi
        if lo > hi:
            return None
        return (max(m_a, math.floor(lo / ROUND) * ROUND), min(m_b, math.ceil(hi / ROUND) * ROUND))

    def slack(self, q: Sequence[float], dqd: Sequence[float], h: float) -> tuple[float, float, float]:
        """See :func:`inertial_slack`."""
        s3, c3 = math.sin(q[2]), math.cos(q[2])
        a = self.mass_a(q[1], s3, c3)
        b = self.mass_b(q[1], s3, c3)
        # each entry's larger magnitude over the two ends, max() pair by pair as before
        m11, m12, m13, m22, m23, m33 = map(max, map(abs, a), map(abs, b))
        d0, d1, d2 = abs(dqd[0]), abs(dqd[1]), abs(dqd[2])
        # sum() of a tuple as before: its rounding differs from a + b + c on newer Pythons
        return (INERTIA_SLACK * sum((m11 * d0, m12 * d1, m13 * d2)) / h,
                INERTIA_SLACK * sum((m12 * d0, m22 * d1, m23 * d2)) / h,
                INERTIA_SLACK * sum((m13 * d0, m23 * d1, m33 * d2)) / h)


@lru_cache(maxsize=16)
def _identification(p: RobotParams) -> _Identification:
    return _Identification(p)


def payload_interval(q: Sequence[float], tau: Sequence[float], p: RobotParams = DEFAULT,
                     tol: float = EFFORT_TOL, slack: Sequence[float] = (0.0, 0.0, 0.0)
                     ) -> tuple[float, float] | None:
    """(m_lo, m_hi) [kg] inside PAYLOAD_RANGE with which efforts ``tau`` hold joints ``q`` at
    rest, each drive within ``tol`` of its limit plus ``slack`` [N.m, N, N.m]; None when no
    payload fits."""
    return _identification(p).interval(q, tau, tol, slack)


def inertial_slack(q: Sequence[float], dqd: Sequence[float], h: float,
                   p: RobotParams = DEFAULT) -> tuple[float, float, float]:
    """INERTIA_SLACK |M(q)| |dqd| / h [N.m, N, N.m]: a bound on the effort that accelerates the arm
    by the speed change ``dqd`` per step h, with the larger inertia of the range's two ends."""
    return _identification(p).slack(q, dqd, h)


def at_rest(qd: Sequence[float]) -> bool:
    """Whether every measured joint speed is below QD_REST."""
    return abs(qd[0]) <= QD_REST and abs(qd[1]) <= QD_REST and abs(qd[2]) <= QD_REST


class PayloadEstimate(Stateful):
    """The payload interval [kg] from the latest measurement at rest (see the module docstring).

    ``interval`` is PAYLOAD_RANGE until the arm has been measured at rest.
    """

    #: the interval, whether the last sample was at rest, its speeds and their change from the one before
    STATE = (Field("interval", float, 2), Field("resting", bool), Field("qd", float, 3),
             Field("dqd", float, 3))

    def __init__(self, params: RobotParams = DEFAULT):
        self.p = params
        self._ident = _identification(params)
        self.reset()

    def reset(self) -> None:
        """Before the first sample: the arm counts as at rest, at zero speed (see the module
        docstring)."""
        self.interval = PAYLOAD_RANGE
        self.resting = True
        self.qd = self.dqd = (0.0, 0.0, 0.0)

    def observe(self, q: Sequence[float], qd: Sequence[float], tau: Sequence[float],
                sat: Sequence[bool], h: float) -> None:
        """One sample of the measured joints, speeds, efforts and saturation flags, h [s] after
        the one before."""
        q0, q1, q2 = q[0], q[1], q[2]
        v0, v1, v2 = qd[0], qd[1], qd[2]
        last = self.qd
        dqd = (v0 - last[0], v1 - last[1], v2 - last[2])
        ident = self._ident
        # at rest: every speed below QD_REST, no drive at its limit, and no joint on an end stop
        # (a joint there is held by the stop, not by its drive)
        rest = (at_rest(qd) and not (sat[0] or sat[1] or sat[2])
                and ident.q_min[0] < q0 < ident.q_max[0] and ident.q_min[1] < q1 < ident.q_max[1]
                and ident.q_min[2] < q2 < ident.q_max[2])
        if rest and self.resting:
            prev = self.dqd
            a, b = abs(dqd[0]), abs(prev[0])
            w0 = b if b > a else a
            a, b = abs(dqd[1]), abs(prev[1])
            w1 = b if b > a else a
            a, b = abs(dqd[2]), abs(prev[2])
            w2 = b if b > a else a
            found = ident.interval(q, tau, EFFORT_TOL, ident.slack(q, (w0, w1, w2), h))
            self.interval = PAYLOAD_RANGE if found is None else found
        self.resting = rest
        self.qd = (float(v0), float(v1), float(v2))
        self.dqd = dqd
