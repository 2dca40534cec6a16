"""Velocity PID joint drives with torque limits (paper Table 5), solved with the arm.

Each joint i has a velocity PID on e_i = r_i - qd_i, where r_i is the speed
reference over one control period of length h, held (the paper's drives) or interpolated
from the previous setpoint (the setpoint modes at the end of this module):

    tau_i = clip(P_i e_i + I_i z_i + D_i (dr_i/h - qdd_i),  -tau_max_i, tau_max_i)

* ``dr_i/h`` is the change of the held reference over the last control period,
  applied for the whole period (the derivative of a held reference is an
  impulse at the period start; this spreads its integral over the period);
* ``qdd_i`` is the joint's own acceleration, so the D term acts as an added
  inertia: unsaturated, (M + diag(D)) qdd = P e + I z + D dr/h - V - g - F.

Why this form: the D gains (500, 500, 50) exceed the joints' own inertia; a
backward-difference D term on the error is unstable at every step size, a
filtered derivative is very stiff, and D on the measurement alone drops a
feedforward the loop needs.  With the torque limits the D qdd term makes an
algebraic loop in qdd, which :func:`solve_drives` solves exactly on the active
set of saturated joints.

Anti-windup: the integrator z_i stops while drive i is saturated and its error
would push it further into the limit (conditional integration).
"""
from __future__ import annotations

from itertools import product

_ALL_SIGNS = tuple(product((0, 1, -1), repeat=3))


def solve_drives(mterms, bias, u, d_gain, tau_max, signs=(0, 0, 0), locked=(False, False, False),
                 tries: int = 8):
    """Accelerations and applied torques of arm + drives at one instant.

    Args:
        mterms: (M11, M12, M13, M22, M23, M33) of the mass matrix.
        bias: V + g + F [N.m, N, N.m].
        u: the drive command without its acceleration term, P e + I z + D dr/h.
        d_gain: D gains; tau_max: torque limits (symmetric).
        signs: active-set guess (-1, 0, +1 per joint), e.g. the last solution.
        locked: joints held at an end stop (qdd = 0; the stop takes the reaction).
        tries: active sets iterated before all are enumerated (a caller that has tried the
            guess itself with :func:`solve_active` passes one less).

    Returns:
        (qdd, tau, signs): accelerations, applied torques, and the active set
        (+1/-1: drive at its upper/lower torque limit).

    The solution is unique: tau = clip(u - D qdd) is monotone in qdd and M is
    positive definite.  The active set is iterated from ``signs`` and, should
    that ever cycle, found by enumerating all 27 sets.
    """
    for _ in range(tries):
        qdd, tau, new = solve_active(mterms, bias, u, d_gain, tau_max, signs, locked)
        if new == signs:
            return qdd, tau, new
        signs = new
    for signs in _ALL_SIGNS:     # pragma: no cover - a safety net; never seen to trigger
        qdd, tau, new = solve_active(mterms, bias, u, d_gain, tau_max, signs, locked)
        if new == signs:
            return qdd, tau, signs
    raise RuntimeError("drive active-set solve found no consistent saturation pattern")


def solve_active(mterms, bias, u, d_gain, tau_max, signs, locked):
    """Solve for one active set (scalar code, no lists): (qdd, tau, the active set it implies)."""
    m11, m12, m13, m22, m23, m33 = mterms
    b1, b2, b3 = bias
    u1, u2, u3 = u
    d1, d2, d3 = d_gain
    t1, t2, t3 = tau_max
    s1, s2, s3 = signs
    l1, l2, l3 = locked
    # row i: locked -> qdd_i = 0; saturated -> M_i qdd = +-tau_max_i - b_i; free -> (M_i + D_i e_i) qdd = u_i - b_i
    a11, a12, a13 = m11, m12, m13
    if l1:
        a11, a12, a13, r1 = 1.0, 0.0, 0.0, 0.0
    elif s1:
        r1 = s1 * t1 - b1
    else:
        a11, r1 = m11 + d1, u1 - b1
    a21, a22, a23 = m12, m22, m23
    if l2:
        a21, a22, a23, r2 = 0.0, 1.0, 0.0, 0.0
    elif s2:
        r2 = s2 * t2 - b2
    else:
        a22, r2 = m22 + d2, u2 - b2
    a31, a32, a33 = m13, m23, m33
    if l3:
        a31, a32, a33, r3 = 0.0, 0.0, 1.0, 0.0
    elif s3:
        r3 = s3 * t3 - b3
    else:
        a33, r3 = m33 + d3, u3 - b3
    # the 3x3 system by cofactors (scalar, no allocation)
    c11 = a22 * a33 - a23 * a32
    c12 = a23 * a31 - a21 * a33
    c13 = a21 * a32 - a22 * a31
    det = a11 * c11 + a12 * c12 + a13 * c13
    x1 = (r1 * c11 + r2 * (a13 * a32 - a12 * a33) + r3 * (a12 * a23 - a13 * a22)) / det
    x2 = (r1 * c12 + r2 * (a11 * a33 - a13 * a31) + r3 * (a13 * a21 - a11 * a23)) / det
    x3 = (r1 * c13 + r2 * (a12 * a31 - a11 * a32) + r3 * (a11 * a22 - a12 * a21)) / det
    qdd = x1, x2, x3
    # tau = clip(u - D qdd), and the active set that implies
    n1 = n2 = n3 = 0
    tau1, tau2, tau3 = u1 - d1 * x1, u2 - d2 * x2, u3 - d3 * x3
    if tau1 > t1:
        n1, tau1 = 1, t1
    elif tau1 < -t1:
        n1, tau1 = -1, -t1
    if tau2 > t2:
        n2, tau2 = 1, t2
    elif tau2 < -t2:
        n2, tau2 = -1, -t2
    if tau3 > t3:
        n3, tau3 = 1, t3
    elif tau3 < -t3:
        n3, tau3 = -1, -t3
    return qdd, (tau1, tau2, tau3), (n1, n2, n3)


# ---------------------------------------------------------------------------
# setpoint modes: how a drive turns the speed setpoints it receives at the communication
# points into the reference its PID follows in between


class HeldSetpoint:
    """The paper's drive: the setpoint received at a communication point is held over the
    step (a zero-order hold), so the reference steps at every communication point."""

    id = 0
    name = "held"
    summary = "held over the step, the paper's drives"
    #: How far [steps] the setpoint is sent ahead so that the drive's mean reference over the
    #: step is the speed asked for: a held setpoint is its own mean.
    ahead = 0.0

    @staticmethod
    def at(r_prev: tuple, r: tuple, frac: float) -> tuple:
        """The reference at ``frac`` (0..1) of the step from setpoint r_prev to r: r."""
        return r

    @staticmethod
    def substep_refs(r_prev: tuple, r: tuple, n: int) -> list:
        """The reference at the start, middle and end of each of n equal substeps: r throughout."""
        refs = (r, r, r)
        return [refs] * n


class InterpolatedSetpoint:
    """A cyclic-synchronous drive: the reference moves linearly from the previous setpoint to
    the one just received over the step, as a servo drive in cyclic synchronous velocity mode
    interpolates between the setpoints of its bus cycle (no steps; its mean lags the setpoint
    by half a step)."""

    id = 1
    name = "interpolated"
    summary = "interpolated linearly from the previous one over the step, as cyclic-synchronous servo drives do"
    #: The ramp's mean over the step is the mean of the two setpoints, half a step behind the new
    #: one: a controller sends its setpoints extrapolated by half a step.
    ahead = 0.5

    @staticmethod
    def at(r_prev: tuple, r: tuple, frac: float) -> tuple:
        """The reference at ``frac`` (0..1) of the step from setpoint r_prev to r."""
        return (r_prev[0] + frac * (r[0] - r_prev[0]), r_prev[1] + frac * (r[1] - r_prev[1]),
                r_prev[2] + frac * (r[2] - r_prev[2]))

    @classmethod
    def substep_refs(cls, r_prev: tuple, r: tuple, n: int) -> list:
        """The reference at the start, middle and end of each of n equal substeps."""
        at = cls.at
        return [(at(r_prev, r, j / n), at(r_prev, r, (j + 0.5) / n), at(r_prev, r, (j + 1) / n))
                for j in range(n)]


#: The setpoint modes by id (the plant FMU's ``setpoint_mode`` parameter).
SETPOINT_MODES = {cls.id: cls for cls in (HeldSetpoint, InterpolatedSetpoint)}
#: The default mode, the paper's held setpoint.
HELD = HeldSetpoint.id


def setpoint_mode(mode: int | str):
    """The setpoint mode class for an id of SETPOINT_MODES or its name; ValueError otherwise."""
    for cls in SETPOINT_MODES.values():
        if mode == cls.name or (isinstance(mode, int) and not isinstance(mode, bool) and mode == cls.id):
            return cls
    raise ValueError(f"setpoint mode {mode!r} unknown; allowed: "
                     + ", ".join(f"{i} ({c.name})" for i, c in SETPOINT_MODES.items()))
