"""The joint-limit guard's scalar code equals its plain reference form, bit for bit.

``wallmo.control.limits`` evaluates the braking terms once per s, keeps the segment and end brakes per
primitive and start pose, and skips the cap where bounds over a path cell show the guard cannot
bind.  The reference below is the guard written out plainly (every term at every call, sums by
``sum()``): on sample states, binding or not, both give the same floats.
"""
from __future__ import annotations

import math
import random

import pytest

from wallmo.control import limits
from wallmo.robot.dynamics import arm_model
from wallmo.robot.kinematics import forward, inverse, solve_jacobian
from wallmo.robot.params import DEFAULT, PAYLOAD_RANGE
from wallmo.control.primitives import LIFT, MOVE, SLIDE
from wallmo.operation.scenarios import INSTALL_Q0, LIFT_Q0
from wallmo.control.limits import BRAKE_SHARE
from wallmo.control.strategies.robust import DEMAND_RISE, SHARE_TRUSTED
from wallmo.system.studies.cases import START

H = 1e-3


def joints(prim, s, xe0, p):
    try:
        return inverse(prim.pose(s, xe0, p), p, check_limits=False)
    except ValueError:
        return None


def reference_brake(prim, s, s_dot, xe0, direction, p, payloads, shares=None):
    q = joints(prim, s, xe0, p)
    if q is None:
        return 0.0, (0.0, 0.0, 0.0)
    r = solve_jacobian(q, prim.tangent(s, xe0, p), p)
    eps = 1e-6
    qa, qb = joints(prim, s - eps, xe0, p), joints(prim, s + eps, xe0, p)
    if qa is None or qb is None:
        return 0.0, r
    ra = solve_jacobian(qa, prim.tangent(s - eps, xe0, p), p)
    rb = solve_jacobian(qb, prim.tangent(s + eps, xe0, p), p)
    dr = tuple((rb[i] - ra[i]) / (2 * eps) for i in range(3))
    sd2 = s_dot * s_dot
    s3, c3 = math.sin(q[2]), math.cos(q[2])
    best = math.inf
    for m in payloads:
        model = arm_model(p.with_payload(m))
        m11, m12, m13, m22, m23, m33 = model.mass(q[1], s3, c3)
        rows = ((m11, m12, m13), (m12, m22, m23), (m13, m23, m33))
        g = model.gravity(q[0], q[1], q[2])
        vg = model.bias(q[0], q[1], q[2], s3, c3, r[0], r[1], r[2], False)
        for i in range(3):
            mr = sum(rows[i][j] * r[j] for j in range(3))
            mdr = sum(rows[i][j] * dr[j] for j in range(3))
            k = -direction * mr
            if abs(k) < 1e-12:
                continue
            e = (mdr + vg[i] - g[i]) * sd2 + g[i]
            left = p.tau_max[i] - (e if k > 0 else -e)
            share = limits.BRAKE_SHARE if shares is None else shares[i]
            best = min(best, max(0.0, share * left / abs(k)))
    return best, r


def reference_guard(prim, *, s_prev, lead, s, s_dot, xe0, h, q, p, s_dot_stick, payloads, rise, shares):
    ds = s - s_prev
    asked = s_dot_stick if s_dot_stick != 0.0 else (s_dot if s_dot != 0.0 else ds / h)
    if asked == 0.0 and ds == 0.0:
        return lead, s, s_dot
    direction = 1.0 if (ds if ds != 0.0 else asked) > 0 else -1.0
    if asked * direction < 0:
        asked = ds / h
    xe0 = tuple(float(v) for v in xe0)
    s_lo, s_hi = limits.path_interval(prim, xe0, p)
    s_end = s_hi if direction > 0 else s_lo
    room = max(0.0, direction * (s_end - s_prev))
    a_rest, rates = reference_brake(prim, s_prev, 0.0, xe0, direction, p, payloads, shares)
    a_rest = min(a_rest, reference_brake(prim, s_end, 0.0, xe0, direction, p, payloads, shares)[0])
    v = min(max(abs(s_dot), abs(s_dot_stick), abs(ds) / h), limits.stop_speed(a_rest, room, h))
    a = min(a_rest, reference_brake(prim, s_prev, v, xe0, direction, p, payloads, shares)[0])
    # a brake built up over rise stops within v^2 / (2 a) + v (h + rise) / 2
    cap = min(limits.stop_speed(a, room, h + rise), limits.measured_cap(q, rates, direction, a, h + rise, p))
    stick_towards_end = s_dot_stick * direction > 0
    if (abs(s_dot) <= cap and abs(ds) <= cap * h * (1 + 1e-12) and s_lo <= s <= s_hi
            and (abs(s_dot_stick) <= cap or not stick_towards_end)):
        return lead, s, s_dot
    speed = min(cap, abs(asked))
    s_new = min(max(s_prev + direction * speed * h, s_lo), s_hi)
    return 0, s_new, (s_new - s_prev) / h


def same(a, b) -> bool:
    """Equal bit for bit (the sign of a zero too; NaN equal to NaN)."""
    return len(a) == len(b) and all(
        (math.isnan(x) and math.isnan(y)) if isinstance(x, float) and x != x else
        (x == y and (not isinstance(x, float) or math.copysign(1, x) == math.copysign(1, y)))
        for x, y in zip(a, b))


STARTS = (LIFT_Q0, INSTALL_Q0, START[("move", -1)], START[("slide", 1)])


#: (rise, shares): the plain guard, and guards with a share per drive as the robust strategy's
GUARDS = [(0.0, None), (0.02, None), (0.0, (SHARE_TRUSTED, 0.85, BRAKE_SHARE)),
          (DEMAND_RISE, (SHARE_TRUSTED, BRAKE_SHARE, 0.9))]


@pytest.mark.parametrize("rise, shares", GUARDS)
@pytest.mark.parametrize("payloads", [PAYLOAD_RANGE, (40.0, 60.0), (118.0, 130.0)])
@pytest.mark.parametrize("prim", (MOVE, SLIDE, LIFT), ids=lambda p: p.name)
def test_scalar_guard_equals_the_reference_on_sample_states(prim, payloads, rise, shares):
    rng = random.Random(f"{prim.name}{payloads}")
    p = DEFAULT
    skipped = bound = 0
    for q0 in STARTS:
        xe0 = forward(q0, p)
        s_lo, s_hi = limits.path_interval(prim, xe0, p)
        for _ in range(150):
            s_prev = rng.uniform(s_lo - 0.02, s_hi + 0.02) if rng.random() < 0.8 else \
                rng.choice((s_lo, s_hi)) - rng.choice((-1, 1)) * rng.uniform(0.0, 3e-3)
            s_dot = rng.choice((-1, 1)) * 10 ** rng.uniform(-3, 0.7)
            s = s_prev + s_dot * H * rng.choice((1.0, 1.0, 0.5, 3.0))
            stick = rng.choice((0.0, s_dot, -s_dot, 2 * s_dot))
            on_path = joints(prim, min(max(s_prev, s_lo), s_hi), xe0, p) or q0
            q = tuple(v + rng.gauss(0.0, 0.01) for v in on_path)
            lead = rng.choice((0, 1, 2, 3))
            kw = dict(s_prev=s_prev, lead=lead, s=s, s_dot=s_dot, xe0=xe0, h=H, q=q, p=p,
                      s_dot_stick=stick, payloads=payloads, rise=rise, shares=shares)
            want = reference_guard(prim, **kw)
            assert same(limits.guard_path(prim, **kw), want), kw
            bound += want != (lead, s, s_dot)
            ds = s - s_prev
            direction = 1.0 if (ds if ds != 0.0 else s_dot) > 0 else -1.0
            g = limits._guarded(prim, xe0, p, payloads)
            room = max(0.0, direction * ((g.s_hi if direction > 0 else g.s_lo) - s_prev))
            skipped += not g.can_bind(s_prev, s, s_dot, ds, stick, direction, room, H, q, rise, shares)
            for sd in (0.0, s_dot):
                assert same(limits.path_brake(prim, s_prev, sd, xe0, direction, p, payloads=payloads),
                            reference_brake(prim, s_prev, sd, xe0, direction, p, payloads))
    assert bound > 50 and skipped > 50      # both ways through the guard were taken
