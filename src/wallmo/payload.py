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

Units: q [rad, m, rad], qd [rad/s, m/s, rad/s], tau [N.m, N, N.m], m [kg].
"""
from __future__ import annotations

import math
from functools import lru_cache
from typing import Sequence

from .dynamics import arm_model
from .params import DEFAULT, PAYLOAD_RANGE, RobotParams
from .state import Field, Stateful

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


@lru_cache(maxsize=16)
def _end_models(p: RobotParams):
    """arm_model of ``p`` at both ends of PAYLOAD_RANGE."""
    return tuple(arm_model(p.with_payload(m)) for m in PAYLOAD_RANGE)


def payload_interval(q: Sequence[float], tau: Sequence[float], p: RobotParams = DEFAULT,
                     tol: float = EFFORT_TOL, slack: Sequence[float] = (0.0, 0.0, 0.0)
                     ) -> tuple[float, float] | None:
    """(m_lo, m_hi) [kg] inside PAYLOAD_RANGE with which efforts ``tau`` hold joints ``q`` at
    rest, each drive within ``tol`` of its limit plus ``slack`` [N.m, N, N.m]; None when no
    payload fits."""
    m_a, m_b = PAYLOAD_RANGE
    ga, gb = (model.gravity(q[0], q[1], q[2]) for model in _end_models(p))
    lo, hi = m_a, m_b
    for i in range(3):
        span = gb[i] - ga[i]
        if abs(span) < SENSITIVITY_MIN * p.tau_max[i]:
            continue
        k = span / (m_b - m_a)                      # effort per kg
        band = tol * p.tau_max[i] + slack[i]
        ends = ((tau[i] - ga[i] - band) / k + m_a, (tau[i] - ga[i] + band) / k + m_a)
        lo, hi = max(lo, min(ends)), min(hi, max(ends))
    if lo > hi:
        return None
    return (max(m_a, math.floor(lo / ROUND) * ROUND), min(m_b, math.ceil(hi / ROUND) * ROUND))


def inertial_slack(q: Sequence[float], dqd: Sequence[float], h: float,
                   p: RobotParams = DEFAULT) -> tuple[float, float, float]:
    """INERTIA_SLACK |M(q)| |dqd| / h [N.m, N, N.m]: a bound on the effort that accelerates the arm
    by the speed change ``dqd`` per step h, with the larger inertia of the range's two ends."""
    s3, c3 = math.sin(q[2]), math.cos(q[2])
    rows = []
    for model in _end_models(p):
        m11, m12, m13, m22, m23, m33 = model.mass(q[1], s3, c3)
        rows.append(((m11, m12, m13), (m12, m22, m23), (m13, m23, m33)))
    return tuple(INERTIA_SLACK * sum(max(abs(r[i][j]) for r in rows) * abs(dqd[j]) for j in range(3)) / h
                 for i in range(3))


def at_rest(qd: Sequence[float]) -> bool:
    """Whether every measured joint speed is below QD_REST."""
    return all(abs(v) <= QD_REST for v in qd)


class PayloadEstimate(Stateful):
    """The payload interval [kg] from the latest measurement at rest (see the module docstring).

    ``interval`` is PAYLOAD_RANGE until the arm has been measured at rest.
    """

    #: the interval, whether the last sample was at rest, its speeds and their change from the one before
    STATE = (Field("interval", float, 2), Field("resting", bool), Field("qd", float, 3),
             Field("dqd", float, 3))

    def __init__(self, params: RobotParams = DEFAULT):
        self.p = params
        self.reset()

    def reset(self) -> None:
        self.interval = PAYLOAD_RANGE
        self.resting = False
        self.qd = self.dqd = (0.0, 0.0, 0.0)

    def observe(self, q: Sequence[float], qd: Sequence[float], tau: Sequence[float],
                sat: Sequence[bool], h: float) -> None:
        """One sample of the measured joints, speeds, efforts and saturation flags, h [s] after
        the one before."""
        p = self.p
        # a joint on an end stop is held by the stop, not by its drive
        free = all(p.q_min[i] < q[i] < p.q_max[i] for i in range(3))
        rest = at_rest(qd) and not any(sat) and free
        dqd = tuple(qd[i] - self.qd[i] for i in range(3))
        if rest and self.resting:
            worst = tuple(max(abs(a), abs(b)) for a, b in zip(dqd, self.dqd))
            found = payload_interval(q, tau, p, slack=inertial_slack(q, worst, h, p))
            self.interval = PAYLOAD_RANGE if found is None else found
        self.resting = rest
        self.qd = tuple(float(v) for v in qd)
        self.dqd = dqd
