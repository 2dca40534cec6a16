"""The WallMo plant: arm dynamics plus velocity-PID drives, integrated with RK4.

One :meth:`Plant.step` advances one control (communication) period h [s] on
the joint speed setpoint qd_ref [rad/s, m/s, rad/s], which the drives hold over
the period or interpolate from the previous one (``setpoint``:
:data:`wallmo.robot.drives.SETPOINT_MODES`, held by default, the paper's).  h_int is
an upper bound on the internal step: the period is split into ceil(h / h_int)
equal RK4 substeps over the state (q, qd, z), z being the drive integrators,
so a period h <= h_int is one substep of length h (:func:`substeps`).  Any
h > 0 is taken, and h may change from one step to the next.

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

from .drives import HELD, setpoint_mode, solve_active, solve_drives
from .dynamics import arm_model
from .kinematics import check_joint_limits, forward
from .params import DEFAULT, H_INT_MAX, RobotParams
from .state import Field, Stateful

#: Most RK4 substeps one step may take: a step that would need more is refused
#: (at h_int = 1 ms, 100 s; it keeps a mistyped step from hanging the caller).
MAX_SUBSTEPS = 100_000
#: No joint locked at an end stop.
_FREE = (False, False, False)


class Plant(Stateful):
    """Arm + drives of WallMo; ``setpoint``: the drives' setpoint mode, an id or name of
    :data:`wallmo.robot.drives.SETPOINT_MODES` (0 "held", the default, or 1 "interpolated").

    Attributes after construction and after every :meth:`step` (3-tuples of
    floats unless noted): ``t`` [s], ``q``, ``qd``, ``tau`` (applied,
    [N.m, N, N.m]), ``sat`` (ints: +1/-1 drive at its upper/lower torque
    limit, 0 free), ``stop`` (bools: joint at an end stop), ``pose``
    (x [m], y [m], theta [rad]); tau and sat are the values at the step's end.
    """

    #: time, (q, qd, z), the held reference and its rate, the drives' active set, the stop locks
    STATE = (Field("t"), Field("_x", float, 9), Field("_r_prev", float, 3), Field("_rdot", float, 3),
             Field("_signs", int, 3), Field("_locked", bool, 3))

    def __init__(self, q0: Sequence[float], payload: float | None = None, h_int: float = 1e-3,
                 params: RobotParams = DEFAULT, setpoint: int | str = HELD):
        if payload is not None:
            params = params.with_payload(payload)
        if not (isinstance(h_int, (int, float)) and math.isfinite(h_int) and h_int > 0):
            raise ValueError(f"h_int = {h_int!r} s must be a finite step > 0 s")
        if h_int > H_INT_MAX:
            raise ValueError(f"h_int = {h_int:.6g} s is larger than {H_INT_MAX} s, "
                             f"the largest internal step at which the plant integrates stably")
        self.setpoint = setpoint_mode(setpoint)
        q0 = tuple(float(v) for v in q0)
        if len(q0) != 3:
            raise ValueError(f"q0 must have 3 joint values, got {len(q0)}")
        check_joint_limits(q0, params)
        self.p = params
        self.h_int = float(h_int)
        self.q0 = q0
        # the inner loop, its constants bound once
        self._derivative = _derivative(params)
        self._pid_d = params.pid_d
        self._h_last, self._n_last = None, 0      # the last step and its number of substeps
        self._q_min, self._q_max = params.q_min, params.q_max
        self.reset()

    # -- state ---------------------------------------------------------------
    def reset(self) -> None:
        """Back to the start pose at rest, t = 0."""
        p = self.p
        g = arm_model(p).gravity(*self.q0)
        self.t = 0.0
        self._x = list(self.q0) + [0.0, 0.0, 0.0] + [g[i] / p.pid_i[i] for i in range(3)]
        self._r_prev = (0.0, 0.0, 0.0)
        self._signs = (0, 0, 0)
        self._locked = _FREE
        self._set_rdot((0.0, 0.0, 0.0))
        self._r = (0.0, 0.0, 0.0)
        self._update_outputs()

    def _state_restored(self) -> None:
        self._x = list(self._x)
        self._set_rdot(self._rdot)
        self._r = self._r_prev      # after a step the held reference is the last one
        self._update_outputs()

    # -- stepping ------------------------------------------------------------
    def step(self, qd_ref: Sequence[float], h: float) -> None:
        """Advance h [s] on the joint speed setpoint qd_ref [rad/s, m/s, rad/s] (held over the
        step, or interpolated to it from the previous one, as ``setpoint`` says).

        h may differ from the previous step's: the drives' D feedforward spreads the
        reference's change since the previous step over this step, whatever its length.
        Raises ValueError (leaving the plant as it was) for a step :func:`substeps` refuses.
        """
        if h == self._h_last:       # substeps(h) of the last step, which it accepted
            n = self._n_last
        else:
            n = substeps(h, self.h_int)
            self._h_last, self._n_last = h, n
        r = r1, r2, r3 = float(qd_ref[0]), float(qd_ref[1]), float(qd_ref[2])
        hs = h / n
        r_prev = p1, p2, p3 = self._r_prev
        self._set_rdot(((r1 - p1) / h, (r2 - p2) / h, (r3 - p3) / h))
        lo, hi = self._q_min, self._q_max
        lo1, lo2, lo3 = lo
        hi1, hi2, hi3 = hi
        for refs in self.setpoint.substep_refs(r_prev, r, n):
            self._r = refs[0]
            x = self._x
            if lo1 < x[0] < hi1 and lo2 < x[1] < hi2 and lo3 < x[2] < hi3:
                self._locked = _FREE        # inside every range: no joint at a stop
            else:
                self._locked = self._stop_locks()
            x = self._rk4(hs, refs)
            if not (lo1 < x[0] < hi1 and lo2 < x[1] < hi2 and lo3 < x[2] < hi3):
                self._clamp()
        self._r = self._r_prev = r
        self.t += h
        self._update_outputs()

    def _set_rdot(self, rdot: tuple[float, float, float]) -> None:
        """The held reference's rate [per s], and the drives' D feedforward D * rdot it gives."""
        self._rdot = rdot
        d1, d2, d3 = self._pid_d
        self._drdot = (d1 * rdot[0], d2 * rdot[1], d3 * rdot[2])

    def _deriv(self, x):
        """State derivative, and the applied torques and active set at state x (see
        :func:`_derivative`); updates the active set."""
        out = self._derivative(x, self._r, self._drdot, self._signs, self._locked)
        self._signs = out[2]
        return out

    def _rk4(self, hs: float, refs) -> list:
        """One RK4 substep of hs [s]; refs: the speed reference at its start, middle and end.
        Returns the new state (also in ``_x``)."""
        x0, x1, x2, x3, x4, x5, x6, x7, x8 = x = self._x
        deriv, drdot, locked = self._derivative, self._drdot, self._locked
        h2 = 0.5 * hs
        r_start, r_mid, r_end = refs
        k1, _, signs = deriv(x, r_start, drdot, self._signs, locked)
        a0, a1, a2, a3, a4, a5, a6, a7, a8 = k1
        k2, _, signs = deriv((x0 + h2 * a0, x1 + h2 * a1, x2 + h2 * a2, x3 + h2 * a3, x4 + h2 * a4,
                              x5 + h2 * a5, x6 + h2 * a6, x7 + h2 * a7, x8 + h2 * a8),
                             r_mid, drdot, signs, locked)
        b0, b1, b2, b3, b4, b5, b6, b7, b8 = k2
        k3, _, signs = deriv((x0 + h2 * b0, x1 + h2 * b1, x2 + h2 * b2, x3 + h2 * b3, x4 + h2 * b4,
                              x5 + h2 * b5, x6 + h2 * b6, x7 + h2 * b7, x8 + h2 * b8),
                             r_mid, drdot, signs, locked)
        c0, c1, c2, c3, c4, c5, c6, c7, c8 = k3
        self._r = r_end
        k4, _, signs = deriv((x0 + hs * c0, x1 + hs * c1, x2 + hs * c2, x3 + hs * c3, x4 + hs * c4,
                              x5 + hs * c5, x6 + hs * c6, x7 + hs * c7, x8 + hs * c8),
                             r_end, drdot, signs, locked)
        self._signs = signs
        d0, d1, d2, d3, d4, d5, d6, d7, d8 = k4
        h6 = hs / 6.0
        self._x = x = [x0 + h6 * (a0 + 2.0 * (b0 + c0) + d0), x1 + h6 * (a1 + 2.0 * (b1 + c1) + d1),
                       x2 + h6 * (a2 + 2.0 * (b2 + c2) + d2), x3 + h6 * (a3 + 2.0 * (b3 + c3) + d3),
                       x4 + h6 * (a4 + 2.0 * (b4 + c4) + d4), x5 + h6 * (a5 + 2.0 * (b5 + c5) + d5),
                       x6 + h6 * (a6 + 2.0 * (b6 + c6) + d6), x7 + h6 * (a7 + 2.0 * (b7 + c7) + d7),
                       x8 + h6 * (a8 + 2.0 * (b8 + c8) + d8)]
        return x

    def _clamp(self) -> None:
        """End stops: clamp each joint into its range, zero its speed into the stop."""
        x, lo, hi = self._x, self._q_min, self._q_max
        for i in (0, 1, 2):
            if x[i] >= hi[i]:
                x[i] = hi[i]
                if x[3 + i] > 0.0:
                    x[3 + i] = 0.0
            elif x[i] <= lo[i]:
                x[i] = lo[i]
                if x[3 + i] < 0.0:
                    x[3 + i] = 0.0

    def _stop_locks(self) -> tuple[bool, bool, bool]:
        """Joints resting at a stop whose free acceleration points into it."""
        x, lo, hi = self._x, self._q_min, self._q_max
        if lo[0] < x[0] < hi[0] and lo[1] < x[1] < hi[1] and lo[2] < x[2] < hi[2]:
            return _FREE
        at = tuple((x[i] >= hi[i] and x[3 + i] >= 0.0) or (x[i] <= lo[i] and x[3 + i] <= 0.0)
                   for i in range(3))
        if not any(at):
            return _FREE
        self._locked = _FREE
        qdd = self._deriv(x)[0][3:6]
        return tuple(at[i] and (qdd[i] > 0.0 if x[i] >= hi[i] else qdd[i] < 0.0)
                     for i in range(3))

    def _update_outputs(self) -> None:
        x = self._x
        _, tau, signs = self._deriv(x)
        self.q = (x[0], x[1], x[2])
        self.qd = (x[3], x[4], x[5])
        self.tau = tau
        self.sat = signs
        lo, hi = self._q_min, self._q_max
        self.stop = (x[0] >= hi[0] or x[0] <= lo[0], x[1] >= hi[1] or x[1] <= lo[1],
                     x[2] >= hi[2] or x[2] <= lo[2])
        self.pose = forward(self.q, self.p)


def _derivative(p: RobotParams):
    """The plant's state derivative for ``p`` as a closure, its constants bound once:
    (x, r, drdot, signs, locked) -> (xdot, tau, signs) at state x = (q, qd, z) on reference r,
    D feedforward drdot, active-set guess signs and end-stop locks.

    The inner loop: scalar code, no containers built but the returned tuples.
    """
    model = arm_model(p)
    mass, bias_of, sin, cos = model.mass, model.bias, math.sin, math.cos
    P1, P2, P3 = p.pid_p
    I1, I2, I3 = p.pid_i
    d_gain, tau_max = p.pid_d, p.tau_max

    def derivative(x, r, drdot, signs, locked):
        q1, q2, q3, w1, v2, w3, z1, z2, z3 = x
        r1, r2, r3 = r
        e1, e2, e3 = r1 - w1, r2 - v2, r3 - w3
        dr1, dr2, dr3 = drdot
        u = (P1 * e1 + I1 * z1 + dr1, P2 * e2 + I2 * z2 + dr2, P3 * e3 + I3 * z3 + dr3)
        s3, c3 = sin(q3), cos(q3)
        mt, bias = mass(q2, s3, c3), bias_of(q1, q2, q3, s3, c3, w1, v2, w3)
        # the drives' active set: the guess first (it holds at almost every call), then iterated
        qdd, tau, new = solve_active(mt, bias, u, d_gain, tau_max, signs, locked)
        if new == signs:
            signs = new
        else:
            qdd, tau, signs = solve_drives(mt, bias, u, d_gain, tau_max, new, locked, tries=7)
        s1, s2, s3 = signs
        # anti-windup: the integrator stops while its drive is saturated and the error pushes further
        if s1 and s1 * e1 > 0:
            e1 = 0.0
        if s2 and s2 * e2 > 0:
            e2 = 0.0
        if s3 and s3 * e3 > 0:
            e3 = 0.0
        if locked is not _FREE:
            lk1, lk2, lk3 = locked
            w1, v2, w3 = (0.0 if lk1 else w1), (0.0 if lk2 else v2), (0.0 if lk3 else w3)
        return (w1, v2, w3, qdd[0], qdd[1], qdd[2], e1, e2, e3), tau, signs

    return derivative


def substeps(h: float, h_int: float) -> int:
    """Number of equal RK4 substeps for a step h [s] at internal step bound h_int [s].

    ceil(h / h_int), and 1 for h <= h_int; a ratio within 1e-9 above an integer
    counts as that integer, so a step that is a multiple of h_int up to rounding
    (e.g. 2 ms at 1 ms) takes exactly that many substeps.  ValueError for h <= 0,
    a NaN or infinite h, or more than MAX_SUBSTEPS substeps.
    """
    if not (math.isfinite(h) and h > 0):
        raise ValueError(f"step h = {h!r} s must be a finite step > 0 s")
    ratio = h / h_int - 1e-9
    if ratio > MAX_SUBSTEPS:        # checked before ceil: the ratio may overflow to inf
        raise ValueError(f"step h = {h!r} s needs {ratio:.3g} RK4 substeps of at most h_int = {h_int!r} s; "
                         f"the plant takes at most MAX_SUBSTEPS = {MAX_SUBSTEPS} per step "
                         f"(h <= {MAX_SUBSTEPS * h_int:g} s)")
    return max(1, math.ceil(ratio))

