"""The acceptance criteria of a run: small units, each giving the failures it finds in a measured run.

A criterion reads the panel as the plant measured it, against what the scenario asks: the path
that the scenario's primitive and the measured start pose define (:meth:`Primitive.deviation`,
:meth:`Primitive.progress`), and the distance the scenario's stick asks for along it.  The
candidate controller's own reference outputs (``x_ref``, ``y_ref``, ``theta_ref``) are in the
result and its plots, but no criterion reads them: a controller cannot pass by reporting a
reference it does not follow, nor fail because it reports none.

Each criterion is an object with ``failures(run) -> list[str]`` (empty: met); a case is a tuple
of them (wallmo.acceptance.cases).  docs/acceptance.md says why each threshold is what it is.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .. import api
from ..control.primitives import BY_MODE, Pose, Primitive
from ..operation.scenarios import POSITION_TOLERANCE, Scenario
from ..robot.params import DEFAULT


def _beyond(value: float, limit: float, text: str, unit: str) -> list[str]:
    """``text`` with the value in its ``{}`` and the limit, if ``value`` [m or rad] is beyond
    ``limit`` or NaN (shown in ``unit``: "mm" or "mrad"); else nothing."""
    if value <= limit:
        return []
    return [f"{text.format(f'{value * 1e3:.3g} {unit}')} (limit {limit * 1e3:g} {unit})"]


def _amount(value: float, unit: str) -> str:
    """A distance along a path for a message: m as mm, rad as mrad."""
    return f"{value * 1e3:.3g} m{unit}"


@dataclass(frozen=True)
class MeasuredRun:
    """A run's result (``data``: fields of wallmo.FIELDS, rows from t = h) and the scenario it ran."""

    scenario: Scenario
    data: np.ndarray

    @cached_property
    def stroke(self) -> "Stroke":
        """The run as one stroke of the scenario's primitive (ValueError for a scenario that
        plays more than one primitive, or none)."""
        return Stroke.measure(self.scenario, self.data)


@dataclass(frozen=True)
class Stroke:
    """One primitive's stroke as the panel made it: ``time`` [s] of each row; ``along`` the
    progress [m or rad, the primitive's ``s_unit``] along the path from the measured start pose
    ``start``, positive in the direction the stick asks for; ``asked`` the distance the stick
    has asked for by each row (the integral of alpha * knob * s_max, >= 0); ``position_error``
    [m] and ``angle_error`` [rad] the distance of each row's pose from the path."""

    primitive: Primitive
    start: Pose
    time: np.ndarray
    along: np.ndarray
    asked: np.ndarray
    position_error: np.ndarray
    angle_error: np.ndarray

    @classmethod
    def measure(cls, scenario: Scenario, data: np.ndarray) -> "Stroke":
        profile = scenario.profile
        modes = set(profile.mode)
        if len(modes) != 1 or next(iter(modes)) not in BY_MODE:
            raise ValueError(f"scenario {scenario.name!r} is not one stroke of one primitive")
        mode = next(iter(modes))
        prim = BY_MODE[mode]
        t = np.asarray(data["time"], float)
        poses = list(zip(np.asarray(data["x"], float), np.asarray(data["y"], float),
                         np.asarray(data["theta"], float)))
        start = poses[0]
        # the stick's asked path speed, integrated exactly over the profile's piecewise-linear rows
        grid = np.union1d(np.asarray(profile.time, float), np.concatenate([[0.0], t]))
        grid = grid[(grid >= 0.0) & (grid <= t[-1])]
        speed = np.array([a * k for _, a, k in map(profile.sample, grid)]) * scenario.s_max[mode - 1]
        cum = np.concatenate([[0.0], np.cumsum(np.diff(grid) * (speed[1:] + speed[:-1]) / 2)])
        asked = np.interp(t, grid, cum)
        direction = math.copysign(1.0, asked[-1]) if asked[-1] else 1.0
        dev = np.array([prim.deviation(p, start, DEFAULT) for p in poses])
        along = np.array([prim.progress(p, start, DEFAULT) for p in poses]) * direction
        return cls(prim, start, t, along, asked * direction, dev[:, 0], dev[:, 1])

    @property
    def unit(self) -> str:
        return self.primitive.s_unit


@dataclass(frozen=True)
class OnPath:
    """The panel stays within ``position`` [m] and ``angle`` [rad] of the path."""

    position: float
    angle: float

    def failures(self, run: MeasuredRun) -> list[str]:
        s = run.stroke
        return (_beyond(float(np.max(s.position_error)), self.position, "path error {}", "mm")
                + _beyond(float(np.max(s.angle_error)), self.angle, "angle error {}", "mrad"))


@dataclass(frozen=True)
class Reaches:
    """The panel travels ``distance`` [m or rad] along the path, the way the stick asks, by the
    end of the run (the stick stays deflected)."""

    distance: float

    def failures(self, run: MeasuredRun) -> list[str]:
        s = run.stroke
        reached = np.nonzero(s.along >= self.distance)[0]
        if len(reached):
            return []
        best = float(np.max(s.along))
        return [f"no progress: the panel travelled {_amount(best, s.unit)} along the path of the "
                f"{_amount(self.distance, s.unit)} the stick asks for by t = {s.time[-1]:.3g} s"
                + _wrong_way(s)]


@dataclass(frozen=True)
class Travels:
    """Where the panel comes to rest: it ends between ``least`` and ``most`` times the
    distance the stick asked for along the path, the way the stick asks."""

    least: float
    most: float

    def failures(self, run: MeasuredRun) -> list[str]:
        s = run.stroke
        end, asked = float(s.along[-1]), float(s.asked[-1])
        share = end / asked
        if share < self.least:
            return [f"no progress: the panel ends {_amount(end, s.unit)} along the path, "
                    f"{_percent(share)} of the {_amount(asked, s.unit)} the stick asks for (at least "
                    f"{_percent(self.least)})" + _wrong_way(s)]
        if share > self.most:
            return [f"overshoot: the panel ends {_amount(end, s.unit)} along the path, {_percent(share)} "
                    f"of the {_amount(asked, s.unit)} the stick asks for (at most {_percent(self.most)})"]
        return []


@dataclass(frozen=True)
class AtRest:
    """The panel is at rest at the end: over the run's last ``window`` [s] its speed along the
    path stays below ``speed`` [m/s or rad/s]."""

    speed: float
    window: float

    def failures(self, run: MeasuredRun) -> list[str]:
        s = run.stroke
        last = s.time >= s.time[-1] - self.window - 1e-12
        v = float(np.max(np.abs(np.diff(s.along[last]) / np.diff(s.time[last]))))
        if v <= self.speed:
            return []
        return [f"not at rest: the panel still moves at {_amount(v, s.unit)}/s along the path in "
                f"the last {self.window * 1e3:g} ms (limit {_amount(self.speed, s.unit)}/s)"]


def _wrong_way(s: Stroke) -> str:
    """"; it went ... the wrong way" when the panel went further against the stick than with it,
    and by more than the path's tolerance (less is the arm's sag or ringing, not a direction)."""
    worst = -float(np.min(s.along))
    return (f"; it went {_amount(worst, s.unit)} the wrong way"
            if worst > POSITION_TOLERANCE and worst > float(np.max(s.along)) else "")


def _percent(share: float) -> str:
    return f"{round(share * 100, 1) + 0.0:g}%"       # + 0.0: no "-0%"


@dataclass(frozen=True)
class Seated:
    """The run ends with the panel top within ``position`` [m] of the scenario's seat
    (rail_x, seat_y) and the panel within ``angle`` [rad] of its target angle."""

    position: float
    angle: float

    def failures(self, run: MeasuredRun) -> list[str]:
        miss, dth = api.target_miss(run.data, run.scenario.targets)
        return (_beyond(miss, self.position, "panel top {} from its seat", "mm")
                + _beyond(dth, self.angle, "final panel angle {}", "mrad"))


@dataclass(frozen=True)
class NoEndStop:
    """No joint reaches an end stop."""

    def failures(self, run: MeasuredRun) -> list[str]:
        stop = api.end_stop_time(run.data)
        return [f"{stop:.3g} s at an end stop"] if stop > 0 else []


@dataclass(frozen=True)
class Finite:
    """No NaN or infinite value in any floating-point column of the result."""

    def failures(self, run: MeasuredRun) -> list[str]:
        n = api.nan_values(run.data)
        return [f"{n} NaN or infinite values"] if n else []


@dataclass(frozen=True)
class EffortsWithinLimits:
    """Every applied drive effort |tau_i| within its limit tau_max_i (Table 3) [N.m, N, N.m]."""

    def failures(self, run: MeasuredRun) -> list[str]:
        if api.efforts_within_limits(run.data):
            return []
        worst = max(float(np.max(np.abs(run.data[f"tau{i + 1}"]))) / DEFAULT.tau_max[i] for i in range(3))
        return [f"drive effort {worst:.3g} x its limit"]
