"""The WallMo plant: arm dynamics plus velocity-PID drives, integrated with RK4.

One :meth:`Plant.step` advances one control (communication) period h [s],
holding the joint speed reference r = qd_ref [rad/s, m/s, rad/s].  The period
is split into ceil(h / h_int) equal RK4 substeps over the state
(q, qd, z), z being the drive integrators.

End stops at Table 3's joint limits: after every substep a joint past its
range is clamped to it and its speed into the stop zeroed; a joint resting at
a stop whose free acceleration points into it is locked (qdd = 0, the stop
takes the reaction) for the next substep.  Each stop has a flag, so nothing
leaves the range silently.

At t = 0 the drive integrators are set to hold the start pose against
gravity (z0 = g(q0) / I), as a real robot holds its pose before moving, so
that a zero reference keeps the arm exactly at rest.
"""
from __future__ import annotations

import math
from typing import Sequence

from .drives import solve_drives
from .dynamics import bias_terms, gravity, mass_matrix_terms
from .kinematics import check_joint_limits, forward
from .params import DEFAULT, RobotParams

#: Largest internal step [s] accepted.  RK4's linear stability limit of the
#: arm + drives, over the poses where the drives can hold 40-130 kg, is
#: 3.09 ms (40 kg, fastest mode 864 rad/s, zeta 0.43; see
#: :func:`rk4_stability_limit`); 2 ms keeps a margin for saturation switching.
H_INT_MAX = 2e-3


class Plant:
    """Arm + drives of WallMo.

    Attributes after construction and after every :meth:`step` (3-tuples of
    floats unless noted): ``t`` [s], ``q``, ``qd``, ``tau`` (applied,
    [N.m, N, N.m]), ``sat`` (ints: +1/-1 drive at its upper/lower torque
    limit, 0 free), ``stop`` (bools: joint at an end stop), ``pose``
    (x [m], y [m], theta [rad]).
    """

    def __init__(self, q0: Sequence[float], payload: float | None = None, h_int: float = 1e-3,
                 params: RobotParams = DEFAULT):
        if payload is not None:
            params = params.with_payload(payload)
        if not (isinstance(h_int, (int, float)) and math.isfinite(h_int) and h_int > 0):
            raise ValueError(f"h_int = {h_int!r} s must be a finite step > 0 s")
        if h_int > H_INT_MAX:
            raise ValueError(f"h_int = {h_int:.6g} s is larger than {H_INT_MAX} s, "
                             f"the largest internal step at which the plant integrates stably")
        q0 = tuple(float(v) for v in q0)
        if len(q0) != 3:
            raise ValueError(f"q0 must have 3 joint values, got {len(q0)}")
        check_joint_limits(q0, params)
        self.p = params
        self.h_int = float(h_int)
        self.q0 = q0
        self.reset()

    # -- state ---------------------------------------------------------------
    def reset(self) -> None:
        """Back to the start pose at rest, t = 0."""
        p = self.p
        g = gravity(self.q0, p)
        self.t = 0.0
        self._x = list(self.q0) + [0.0, 0.0, 0.0] + [float(g[i]) / p.pid_i[i] for i in range(3)]
        self._r_prev = (0.0, 0.0, 0.0)
        self._signs = (0, 0, 0)
        self._locked = (False, False, False)
        self._rdot = (0.0, 0.0, 0.0)
        self._r = (0.0, 0.0, 0.0)
        self._update_outputs()

    def get_state(self) -> tuple:
        """Everything needed to resume bit-identically (floats and ints)."""
        return (self.t, *self._x, *self._r_prev, *self._rdot, *self._signs,
                *(int(b) for b in self._locked))

    def set_state(self, state: Sequence[float]) -> None:
        """Restore a state from :meth:`get_state`."""
        s = tuple(state)
        self.t = float(s[0])
        self._x = [float(v) for v in s[1:10]]
        self._r_prev = tuple(float(v) for v in s[10:13])
        self._rdot = tuple(float(v) for v in s[13:16])
        self._signs = tuple(int(v) for v in s[16:19])
        self._locked = tuple(bool(v) for v in s[19:22])
        self._r = self._r_prev      # after a step the held reference is the last one
        self._update_outputs()

    # -- stepping ------------------------------------------------------------
    def step(self, qd_ref: Sequence[float], h: float) -> None:
        """Advance h [s] holding the joint speed reference qd_ref [rad/s, m/s, rad/s]."""
        if not (math.isfinite(h) and h > 0):
            raise ValueError(f"step h = {h!r} s must be > 0 s")
        r = (float(qd_ref[0]), float(qd_ref[1]), float(qd_ref[2]))
        n = max(1, math.ceil(h / self.h_int - 1e-9))
        hs = h / n
        r_prev = self._r_prev
        self._r = r
        self._rdot = ((r[0] - r_prev[0]) / h, (r[1] - r_prev[1]) / h, (r[2] - r_prev[2]) / h)
        for _ in range(n):
            self._locked = self._stop_locks()
            self._rk4(hs)
            self._clamp()
        self._r_prev = r
        self.t += h
        self._update_outputs()

    def _deriv(self, x):
        """State derivative, and the applied torques and active set at state x."""
        p = self.p
        q = (x[0], x[1], x[2])
        qd = (x[3], x[4], x[5])
        r, rdot = self._r, self._rdot
        e = (r[0] - qd[0], r[1] - qd[1], r[2] - qd[2])
        P, I, D = p.pid_p, p.pid_i, p.pid_d
        u = (P[0] * e[0] + I[0] * x[6] + D[0] * rdot[0],
             P[1] * e[1] + I[1] * x[7] + D[1] * rdot[1],
             P[2] * e[2] + I[2] * x[8] + D[2] * rdot[2])
        mt = mass_matrix_terms(q[1], math.sin(q[2]), math.cos(q[2]), p)
        bias = bias_terms(q, qd, p)
        qdd, tau, signs = solve_drives(mt, bias, u, D, p.tau_max, self._signs, self._locked)
        self._signs = signs
        zd = tuple(0.0 if (signs[i] and signs[i] * e[i] > 0) else e[i] for i in range(3))
        if any(self._locked):
            qd = tuple(0.0 if self._locked[i] else qd[i] for i in range(3))
        return (qd[0], qd[1], qd[2], qdd[0], qdd[1], qdd[2], zd[0], zd[1], zd[2]), tau, signs

    def _rk4(self, hs: float) -> None:
        x = self._x
        k1 = self._deriv(x)[0]
        x2 = [x[i] + 0.5 * hs * k1[i] for i in range(9)]
        k2 = self._deriv(x2)[0]
        x3 = [x[i] + 0.5 * hs * k2[i] for i in range(9)]
        k3 = self._deriv(x3)[0]
        x4 = [x[i] + hs * k3[i] for i in range(9)]
        k4 = self._deriv(x4)[0]
        h6 = hs / 6.0
        self._x = [x[i] + h6 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]) for i in range(9)]

    def _clamp(self) -> None:
        """End stops: clamp each joint into its range, zero its speed into the stop."""
        x, p = self._x, self.p
        for i in range(3):
            lo, hi = p.q_min[i], p.q_max[i]
            if x[i] >= hi:
                x[i] = hi
                if x[3 + i] > 0.0:
                    x[3 + i] = 0.0
            elif x[i] <= lo:
                x[i] = lo
                if x[3 + i] < 0.0:
                    x[3 + i] = 0.0

    def _stop_locks(self) -> tuple[bool, bool, bool]:
        """Joints resting at a stop whose free acceleration points into it."""
        x, p = self._x, self.p
        at = [(x[i] >= p.q_max[i] and x[3 + i] >= 0.0) or (x[i] <= p.q_min[i] and x[3 + i] <= 0.0)
              for i in range(3)]
        if not any(at):
            return (False, False, False)
        self._locked = (False, False, False)
        qdd = self._deriv(x)[0][3:6]
        return tuple(at[i] and (qdd[i] > 0.0 if x[i] >= p.q_max[i] else qdd[i] < 0.0)
                     for i in range(3))

    def _update_outputs(self) -> None:
        x, p = self._x, self.p
        _, tau, signs = self._deriv(x)
        self.q = (x[0], x[1], x[2])
        self.qd = (x[3], x[4], x[5])
        self.tau = tau
        self.sat = signs
        self.stop = tuple(x[i] >= p.q_max[i] or x[i] <= p.q_min[i] for i in range(3))
        self.pose = forward(self.q, p)


def rk4_stability_limit(plant: Plant) -> float:
    """Largest RK4 step [s] that is stable for the arm + drives linearised at its state.

    Linearises the state derivative numerically (central differences) and
    bisects for the largest h with |R(lambda h)| <= 1 for every eigenvalue,
    R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24.  A drive at its limit makes a
    mode unstable in continuous time (the arm falls); the result is then 0.
    """
    import numpy as np

    x0 = list(plant._x)
    eps = 1e-7
    a = np.zeros((9, 9))
    for j in range(9):
        xp, xm = list(x0), list(x0)
        xp[j] += eps
        xm[j] -= eps
        a[:, j] = (np.array(plant._deriv(xp)[0]) - np.array(plant._deriv(xm)[0])) / (2 * eps)
    lam = np.linalg.eigvals(a)

    def stable(h: float) -> bool:
        z = lam * h
        return bool(np.all(np.abs(1 + z + z ** 2 / 2 + z ** 3 / 6 + z ** 4 / 24) <= 1 + 1e-12))

    lo, hi = 0.0, 0.1
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return lo
