"""Figures of merit of a run: path error per primitive, saturation time, leader switches.

Works on any structured array with the fields of :data:`wallmo.signals.FIELDS`
(the reference simulation's, or a co-simulation result with its time label
aligned).

Path error is the distance of the tool pose from the active primitive's
path, computed from the controller's reference (which lies on the path):

* Lift:  position |x - x_ref|, angle |theta - theta_ref|;
* Move:  position |y - y_ref|, angle |theta - theta_ref|;
* Slide: position from x - x_ref and from the y(theta) relation, i.e.
  (y - 2 delta_y cos theta) - (y_ref - 2 delta_y cos theta_ref); theta is the
  path parameter, so there is no angle error;
* hold:  position |(x, y) - (x_ref, y_ref)|, angle |theta - theta_ref|.

The controller acts on row k-1's inputs, so the active primitive on row k is
the joystick mode of row k-1; and it starts on its second step, so rows
before t = 2h carry no reference and are left out.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from .control.primitives import Mode
from .operation.scenarios import ANGLE_TOLERANCE, LIFT_DISTANCE, POSITION_TOLERANCE
from .robot.params import DEFAULT, RobotParams


def active_mode(r: np.ndarray) -> np.ndarray:
    """The primitive the controller's reference on each row belongs to."""
    mode = np.asarray(r["mode"]).astype(int)
    return np.concatenate([mode[:1], mode[:-1]])


def valid_rows(r: np.ndarray) -> np.ndarray:
    """Rows that carry a controller reference: from the second communication point on.

    The controller ignores the inputs of its first step, so its first reference is the one
    it outputs at the second point.  A result from t = 0 (the core's) has it on row 2, one
    from the first point (fmpy's, aligned) on row 1; by row, so that steps may vary.
    """
    t = np.asarray(r["time"], float)
    ok = np.ones(len(t), bool)
    ok[:2 if len(t) and t[0] == 0.0 else 1] = False
    return ok


def path_error(r: np.ndarray, p: RobotParams = DEFAULT) -> tuple[np.ndarray, np.ndarray]:
    """(position error [m], angle error [rad]) of every row; NaN where there is no reference."""
    mode = active_mode(r)
    dx = r["x"] - r["x_ref"]
    dy = r["y"] - r["y_ref"]
    dth = r["theta"] - r["theta_ref"]
    dys = (r["y"] - 2 * p.delta_y * np.cos(r["theta"])) - (r["y_ref"] - 2 * p.delta_y * np.cos(r["theta_ref"]))
    pos = np.select([mode == Mode.LIFT, mode == Mode.MOVE, mode == Mode.SLIDE],
                    [np.abs(dx), np.abs(dy), np.hypot(dx, dys)], default=np.hypot(dx, dy))
    ang = np.where(mode == Mode.SLIDE, 0.0, np.abs(dth))
    ok = valid_rows(r)
    return np.where(ok, pos, np.nan), np.where(ok, ang, np.nan)


def leader_switches(r: np.ndarray) -> int:
    """Number of changes of the leading joint (eq. 6's i*; robust: the limiting joint)."""
    return int(np.count_nonzero(np.diff(np.asarray(r["lead"]))))


def max_switches_per_s(r: np.ndarray, window: float = 1.0) -> int:
    """Largest number of leader changes within any ``window`` [s] of the run."""
    t = np.asarray(r["time"], float)
    at = t[1:][np.diff(np.asarray(r["lead"])) != 0]
    if not len(at):
        return 0
    return int(max(np.searchsorted(at, a + window - 1e-12, side="right") - k for k, a in enumerate(at)))


#: Units of the columns :func:`with_path_error` adds.
PATH_ERROR_UNITS = {"path_error_mm": "mm", "angle_error_mrad": "mrad"}


def with_path_error(r: np.ndarray, p: RobotParams = DEFAULT) -> np.ndarray:
    """A copy of a result with the path error columns of :data:`PATH_ERROR_UNITS` (NaN: no reference)."""
    pos, ang = path_error(r, p)
    out = np.zeros(len(r), r.dtype.descr + [(n, np.float64) for n in PATH_ERROR_UNITS])
    for f in r.dtype.names:
        out[f] = r[f]
    out["path_error_mm"] = pos * 1e3
    out["angle_error_mrad"] = ang * 1e3
    return out


#: The controller's reference outputs: 0.0 before its first reference (not a pose).
REFERENCE_FIELDS = ("x_ref", "y_ref", "theta_ref")


def result_table(r: np.ndarray, p: RobotParams = DEFAULT) -> np.ndarray:
    """A result as a results.csv holds it: :func:`with_path_error`, and the reference left
    undefined (NaN) on the rows before the controller's first one (:func:`valid_rows`)."""
    out = with_path_error(r, p)
    ok = valid_rows(r)
    for f in REFERENCE_FIELDS:
        out[f] = np.where(ok, out[f], np.nan)
    return out


def reported(r: np.ndarray, field: str) -> bool:
    """Whether the result holds ``field``: a substitute controller may output no reference (a
    field of :data:`REFERENCE_FIELDS` that is NaN on every row is one it does not report)."""
    return field not in REFERENCE_FIELDS or not bool(np.all(np.isnan(np.asarray(r[field], float))))


def nan_values(r: np.ndarray) -> int:
    """Number of non-finite values in the result's floating-point columns that it reports
    (:func:`reported`)."""
    return int(sum(np.count_nonzero(~np.isfinite(r[f])) for f in r.dtype.names
                   if r.dtype[f].kind == "f" and reported(r, f)))


def max_error(err: np.ndarray, r: np.ndarray) -> float:
    """The largest finite value of a path error column of ``r`` [as ``err``]; 0.0 on a run too
    short to have a reference, NaN ("not reported") if the controller reports none."""
    if np.any(np.isfinite(err)):
        return float(np.nanmax(err))
    return 0.0 if all(reported(r, f) for f in REFERENCE_FIELDS) else math.nan


def time_to_reach(r: np.ndarray, field: str, delta: float) -> float:
    """First time [s] at which ``field`` has moved by ``delta`` from its start (inf if never)."""
    v = np.asarray(r[field], float)
    moved = (v - v[0]) * math.copysign(1.0, delta) >= abs(delta)
    idx = np.nonzero(moved)[0]
    return float(r["time"][idx[0]]) if len(idx) else math.inf


def lift_time(r: np.ndarray) -> float:
    """First time [s] at which the panel has risen LIFT_DISTANCE (inf if never)."""
    return time_to_reach(r, "y", LIFT_DISTANCE)


def summary(r: np.ndarray, targets: dict[str, float] | None = None,
            p: RobotParams = DEFAULT) -> dict[str, Any]:
    """Figures of merit of a run, in SI units with the unit in each key's name."""
    t = np.asarray(r["time"], float)
    h = float(t[1] - t[0]) if len(t) > 1 else 0.0
    pos, ang = path_error(r, p)
    mode = active_mode(r)
    out: dict[str, Any] = {
        "duration_s": float(t[-1]),
        "max_path_error_mm": max_error(pos, r) * 1e3,
        "max_angle_error_mrad": max_error(ang, r) * 1e3,
        "leader_switches": leader_switches(r),
        "max_switches_per_s": max_switches_per_s(r),
        "moving_time_s": float(np.count_nonzero(np.abs(r["s_dot"]) > 0) * h),
    }
    for i in (1, 2, 3):
        out[f"time_at_limit_{i}_s"] = float(np.count_nonzero(r[f"sat{i}"]) * h)
    for i in (1, 2, 3):
        out[f"end_stop_{i}_s"] = float(np.count_nonzero(r[f"stop{i}"]) * h)
    for m in Mode:
        sel = (mode == m) & np.isfinite(pos)
        if m != Mode.HOLD and np.any(sel):
            name = m.label
            out[f"{name}_path_error_mm"] = float(np.max(pos[sel])) * 1e3
            out[f"{name}_angle_error_mrad"] = float(np.max(ang[sel])) * 1e3
    out["nan_values"] = nan_values(r)
    if targets:
        end = r[-1]
        if "rail_x" in targets and "seat_y" in targets:
            miss = math.hypot(float(end["x"]) - targets["rail_x"], float(end["y"]) - targets["seat_y"])
            out["target_miss_mm"] = miss * 1e3
            out["final_theta_mrad"] = float(end["theta"]) * 1e3
            out["targets_hit"] = bool(miss <= POSITION_TOLERANCE and abs(float(end["theta"])) <= ANGLE_TOLERANCE)
            out["seated_s"] = seated_time(r, targets["rail_x"], targets["seat_y"])
    return out


def seated_time(r: np.ndarray, rail_x: float, seat_y: float, tol_m: float = POSITION_TOLERANCE,
                tol_rad: float = ANGLE_TOLERANCE) -> float:
    """Time [s] from which the panel top stays within ``tol_m`` of (rail_x, seat_y) and the panel
    within ``tol_rad`` of vertical to the end of the run (inf if it is not there at the end)."""
    miss = np.hypot(np.asarray(r["x"], float) - rail_x, np.asarray(r["y"], float) - seat_y)
    ok = (miss <= tol_m) & (np.abs(np.asarray(r["theta"], float)) <= tol_rad)
    if not ok[-1]:
        return math.inf
    out = np.nonzero(~ok)[0]
    return float(r["time"][out[-1] + 1] if len(out) else r["time"][0])
