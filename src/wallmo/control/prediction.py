"""Exchange-delay compensation: the joint state predicted for the time the controller's output acts.

Under a co-simulation master's coupling the controller works on measurements
taken ``delay`` communication steps before the plant starts to hold the
reference it computes from them (Jacobi coupling, as fmpy's SSP master and
libcosim's fixed-step algorithm step: one; Gauss-Seidel: none), and the plant
then holds that reference over one more step.  Acting on the measured state
commands the joint speeds of a pose the arm has already left: along a path
that is curved in joint space the arm lags by about delay + 1/2 steps and
leaves the path in proportion to the step.

:class:`Predictor` extrapolates the measured state to the middle of the hold,
``(delay + 1/2) h`` after the measurement, where a held reference sets the
joint's mean speed.  Over the steps in between the plant holds the speeds the
controller asked for before, which it keeps; a joint whose drive is at its
effort limit does not follow its reference and is extrapolated from its
measured speed and acceleration instead.  The controller then commands, from
the predicted state, the path's joint speed for that time, so the error falls
with the square of the step.

A drive does not quite reach a reference that changes at every step: its P
term kicks at each change, and where the kick meets the effort limit within the
step (the joint-3 drive at 1 ms, whose gain is large for its limit) its
integrator stops for part of the step and the joint falls behind by a steady
``lag``.  The predictor measures it, the speed held over the last step against
the distance the joint moved in it, averaged over :data:`LAG_TIME`, and adds it
to the reference it sends, so that the joint moves at the speed asked for.

Units: q [rad, m, rad], qd [rad/s, m/s, rad/s], h [s].
"""
from __future__ import annotations

import math
from typing import Sequence

from ..robot.drives import HELD, setpoint_mode
from ..robot.params import DEFAULT, RobotParams
from ..robot.state import Field, Stateful

#: Steps between a measurement and the start of the hold of the reference computed from it under
#: Jacobi coupling (every component acts on the others' outputs of the previous communication point).
JACOBI_DELAY = 1
#: Largest delay [steps] the controller compensates (the speeds it keeps for it).
MAX_DELAY = 4
#: Time over which a drive's lag behind its reference is averaged [s]: longer than the period of
#: the slowest drive mode (44 Hz, 23 ms), so that the steady lag is learnt and not the ringing.
LAG_TIME = 20e-3
#: Speeds kept: the ``delay`` in flight, the one held over the last step and the one before it.
_KEPT = MAX_DELAY + 2

Vec = tuple[float, float, float]


class Predictor(Stateful):
    """The joint state (q, qd) at ``(delay + 1/2) h`` after the measurement, and the reference
    that moves each joint at the speed asked for.

    Args:
        delay: communication steps from a measurement to the start of the hold
            of the reference computed from it, 0 to :data:`MAX_DELAY`.
        params: the joint ranges (a joint at an end stop has no lag to learn).
        setpoint: the setpoint mode of the drives (:data:`wallmo.robot.drives.SETPOINT_MODES`): an
            interpolating drive's reference over a step has the mean of the last two setpoints, so
            each setpoint is sent ``ahead`` = 1/2 step extrapolated from the last two speeds asked for.
    """

    #: the speeds asked for, newest first; each drive's lag; the last measured joints and their step
    STATE = (Field("asked", float, 3 * _KEPT), Field("lag", float, 3), Field("q_seen", float, 3),
             Field("h_seen"))

    def __init__(self, delay: int = JACOBI_DELAY, params: RobotParams = DEFAULT, setpoint: int | str = HELD):
        if isinstance(delay, bool) or not isinstance(delay, int) or not 0 <= delay <= MAX_DELAY:
            raise ValueError(f"delay = {delay!r} must be a whole number of communication steps "
                             f"in [0, {MAX_DELAY}]")
        self.delay = delay
        self.p = params
        self._q_min, self._q_max = params.q_min, params.q_max
        self._gain_h = self._gain = 0.0     # the lag's averaging gain for the step _gain_h
        self.ahead = setpoint_mode(setpoint).ahead
        self.reset()

    def reset(self) -> None:
        """Nothing asked for yet, no measurement seen."""
        self.asked = (0.0,) * (3 * _KEPT)
        self.lag = (0.0, 0.0, 0.0)
        self.q_seen = (0.0, 0.0, 0.0)
        self.h_seen = 0.0

    def predict(self, q: Sequence[float], qd: Sequence[float], sat: Sequence[bool], h: float
                ) -> tuple[Vec, Vec]:
        """(q, qd) predicted at the middle of the hold of the reference computed now from the
        measurement (q, qd, sat); h [s] is this step's length, taken for the steps to come."""
        d, asked = self.delay, self.asked
        if self.h_seen > 0.0:
            self._learn_lag(q, sat)
        tau = (d + 0.5) * h
        half_h = 0.5 * h
        out = []
        for i in (0, 1, 2):
            if sat[i]:
                out.append((q[i] + qd[i] * tau, qd[i]))
            else:
                in_flight = 0               # as sum() adds them up
                for j in range(d):
                    in_flight += asked[3 * j + i]
                # the speed the new reference will ask for, extrapolated from the last two
                nxt = 2.0 * asked[i] - asked[3 + i]
                # the first half of the hold, at the speed a quarter of a step into it
                out.append((q[i] + h * in_flight + half_h * (0.25 * asked[i] + 0.75 * nxt), nxt))
        self.q_seen = (float(q[0]), float(q[1]), float(q[2]))
        self.h_seen = float(h)
        (q1, qd1), (q2, qd2), (q3, qd3) = out
        return (q1, q2, q3), (qd1, qd2, qd3)

    def _learn_lag(self, q: Sequence[float], sat: Sequence[bool]) -> None:
        """Average each drive's shortfall over the last step into its lag.  A drive at its
        limit, or a joint at an end stop, does not lag: it cannot follow.  A lag comes from the
        reference's change at the start of the step, so it is kept no larger than that change
        (a joint that does not move at all, e.g. an input held by hand, learns no more)."""
        hs = self.h_seen
        if hs != self._gain_h:
            self._gain_h, self._gain = hs, 1.0 - math.exp(-hs / LAG_TIME)
        gain = self._gain
        held = 3 * self.delay      # index of the speed held over the last step
        asked, q_seen, lo, hi = self.asked, self.q_seen, self._q_min, self._q_max
        lag = list(self.lag)
        for i in (0, 1, 2):
            if sat[i] or not lo[i] < q[i] < hi[i]:
                continue
            moved = (q[i] - q_seen[i]) / hs
            speed = asked[held + i]
            change = speed - asked[held + 3 + i]
            # min(max(v, -bound), bound), as min and max pick (the first of equals)
            v, bound = lag[i] + gain * (speed - moved), abs(change)
            if -bound > v:
                v = -bound
            lag[i] = bound if bound < v else v
        self.lag = (lag[0], lag[1], lag[2])

    def reference(self, qd_asked: Sequence[float]) -> Vec:
        """The reference to send for the joint speeds ``qd_asked``: each drive's lag added, and
        sent ``ahead`` of the drive's interpolation.  Keeps the speeds asked for."""
        last = self.asked
        self.asked = (float(qd_asked[0]), float(qd_asked[1]), float(qd_asked[2])) + last[:-3]
        lag = self.lag
        ref = (qd_asked[0] + lag[0], qd_asked[1] + lag[1], qd_asked[2] + lag[2])
        if self.ahead:
            k = self.ahead
            ref = (ref[0] + k * (qd_asked[0] - last[0]), ref[1] + k * (qd_asked[1] - last[1]),
                   ref[2] + k * (qd_asked[2] - last[2]))
        return ref
