"""The saturation study: strokes at which the nominal controller saturates a drive.

Each case is one primitive driven at full stick in one direction, for one
payload.  The start poses are chosen so that the whole stroke, with the
distance a lagging panel may overshoot while it brakes, stays inside the
joint ranges (with a 0.04 margin) and holdable at 130 kg (gravity below 80 %
of every effort limit): a case that no controller could finish safely would
measure the workspace, not the controller.

* Lift up (the paper's Section 6 case, from its start pose): the stick goes
  to full in 0.02 s and stays there; the run lasts ``LIFT_WINDOW`` times the
  time-optimal time to y0 + 0.3 m for that payload, so it ends while the
  panel still rises, as in the paper's Figs. 9 and 11.  The time to
  y0 + 0.3 m is compared with the bound.
* Lift down, Slide and Move, both directions: a stroke (ramp, hold, ramp
  back to 0) and 0.4 s in all, so braking at the limits is part of the case.

The time-optimal bound is :mod:`wallmo.system.studies.time_optimal` (scipy); the
cases themselves are plain scenarios.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ...operation.scenarios import LIFT_Q0, Scenario, get

#: Payloads of the study [kg]: the specified range's ends and the paper's.
PAYLOADS = (40.0, 90.0, 130.0)
#: Payloads at which the Lift time is compared with the time-optimal bounds [kg].
BOUND_PAYLOADS = (40.0, 60.0, 90.0, 110.0, 130.0)
#: Length of a Lift-up run, in units of its time-optimal time.
LIFT_WINDOW = 1.3
#: Start joints per (primitive, direction) [rad, m, rad].
START = {
    ("lift", 1): LIFT_Q0,
    ("lift", -1): (1.25, 1.15, 0.55),
    ("move", 1): (1.25, 0.75, 0.65),
    ("move", -1): (0.95, 0.95, 0.95),
    ("slide", 1): (1.25, 0.75, 0.35),
    ("slide", -1): (0.85, 0.9, 1.05),
}
#: Path speeds per primitive (Move [m/s], Slide [rad/s], Lift [m/s]); Lift: the paper's and a faster one.
SPEEDS = {"lift": (3.0, 4.32), "slide": (3.0,), "move": (1.5,)}
#: The stick's top speed [m/s] of the comparison with the bounds: the faster Lift, above what the
#: optimal motions reach (at 40 kg they peak at 4.33 m/s, so the cap costs 0.2 ms of the free bound).
BOUND_SPEED = SPEEDS["lift"][-1]
#: Stick ramp and hold of a stroke [s]; Lift up holds until the end (None).
STROKE = {("lift", 1): (0.02, None), ("lift", -1): (0.02, 0.04),
          ("move", 1): (0.05, 0.1), ("move", -1): (0.05, 0.1),
          ("slide", 1): (0.05, 0.03), ("slide", -1): (0.05, 0.03)}
#: Duration of a stroke case [s].
STROKE_TIME = 0.4
#: Communication steps of the step study [s].
STEPS = (0.25e-3, 0.5e-3, 1e-3, 2e-3)
#: The step study's Lift-up cases at 3 m/s (parameters of the lift scenario): from a start pose
#: where no drive saturates at the samples, and the paper's own (joint 1 saturates).
STEP_CASES = {
    "unsaturated": dict(q0=(0.7884, 0.8022, 1.1243), payload=64.2, s_max=3.0, ramp=0.2, stop_time=0.6),
    "paper's Lift": dict(s_max=3.0),
}

#: The varying-step study: the `lift` scenario with communication steps drawn uniformly in
#: VARYING_STEP_RANGE [s], one sequence per seed of VARYING_STEP_SEEDS.
VARYING_STEP_RANGE = (0.25e-3, 2e-3)
VARYING_STEP_SEEDS = (17, 1, 2, 3)


def varying_steps(seed: int, stop_time: float, lo: float = VARYING_STEP_RANGE[0],
                  hi: float = VARYING_STEP_RANGE[1]) -> np.ndarray:
    """Communication steps [s] drawn uniformly in [lo, hi] (numpy's generator from ``seed``)
    until their sum reaches stop_time - hi [s]: the run ends there."""
    rng = np.random.default_rng(seed)
    steps: list[float] = []
    total = 0.0
    while total < stop_time - hi:
        steps.append(float(rng.uniform(lo, hi)))
        total += steps[-1]
    return np.array(steps)


@dataclass(frozen=True)
class StudyCase:
    """One stroke: ``primitive`` at ``s_max`` in ``direction`` (+1/-1) with ``payload`` [kg]."""

    primitive: str
    direction: int
    s_max: float
    payload: float

    @property
    def name(self) -> str:
        return f"{self.primitive}{'+' if self.direction > 0 else '-'}{self.s_max:g}"

    @property
    def timed(self) -> bool:
        """Whether the case measures the time to y0 + scenarios.LIFT_DISTANCE."""
        return self.primitive == "lift" and self.direction > 0

    def scenario(self, bound: float | None = None, **params) -> Scenario:
        """The scenario; a timed case needs its time-optimal ``bound`` [s] for its length."""
        return get(self.primitive, **self.params(bound, **params))

    def params(self, bound: float | None = None, **params) -> dict:
        """Parameters of :func:`wallmo.operation.scenarios.get` for this case (``params`` override them)."""
        ramp, hold = STROKE[(self.primitive, self.direction)]
        if self.timed:
            if bound is None:
                raise ValueError(f"{self.name}: a Lift-up case needs its time-optimal bound")
            stop = math.ceil(LIFT_WINDOW * bound * 100.0) / 100.0
        else:
            stop = STROKE_TIME
        args = dict(q0=START[(self.primitive, self.direction)], payload=self.payload,
                    s_max=self.s_max, ramp=ramp, hold=hold, alpha=float(self.direction),
                    stop_time=stop)
        args.update(params)
        return args


def cases(payloads=PAYLOADS) -> list[StudyCase]:
    """Every case of the study, payload by payload."""
    out = []
    for m in payloads:
        for prim in ("lift", "slide", "move"):
            for d in (1, -1):
                for v in SPEEDS[prim]:
                    out.append(StudyCase(prim, d, v, float(m)))
    return out
