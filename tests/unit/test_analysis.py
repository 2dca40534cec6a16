"""Path error per primitive and the run summary, on hand-made rows."""
import math

import numpy as np
import pytest

from wallmo.analysis import leader_switches, path_error, summary, time_to_reach
from wallmo.robot.params import DEFAULT
from wallmo.simulation import DTYPE


def rows(n, mode, **cols):
    r = np.zeros(n, DTYPE)
    r["time"] = np.arange(n) * 1e-3
    r["mode"] = mode
    for k, v in cols.items():
        r[k] = v
    return r


def test_lift_error_uses_x_and_theta_only():
    r = rows(5, 3, x=1.0, x_ref=0.998, y=2.0, y_ref=1.5, theta=0.01, theta_ref=0.0)
    pos, ang = path_error(r)
    assert np.isnan(pos[:2]).all()             # no reference before the controller's 2nd step
    assert pos[2:] == pytest.approx(0.002) and ang[2:] == pytest.approx(0.01)


def test_move_error_uses_y_and_theta_only():
    r = rows(5, 1, x=1.3, x_ref=1.0, y=2.0, y_ref=2.001, theta=0.0, theta_ref=0.0)
    pos, _ = path_error(r)
    assert pos[3] == pytest.approx(0.001)


def test_slide_error_uses_x_and_the_y_theta_relation():
    th_ref, th = 0.1, 0.12
    y_ref = 1.6
    on_path_y = y_ref + 2 * DEFAULT.delta_y * (math.cos(th) - math.cos(th_ref))
    r = rows(5, 2, x=0.5, x_ref=0.5, y=on_path_y, y_ref=y_ref, theta=th, theta_ref=th_ref)
    pos, ang = path_error(r)
    assert pos[3] == pytest.approx(0.0, abs=1e-15) and ang[3] == 0.0
    r["y"] += 0.003
    r["x"] += 0.004
    assert path_error(r)[0][3] == pytest.approx(0.005)


def test_summary_counts_saturation_switches_and_targets():
    r = rows(10, 3, lead=[0, 0, 1, 1, 3, 3, 1, 0, 0, 0], sat1=[0, 0, 1, 1, 1, 0, 0, 0, 0, 0])
    r["x"], r["y"] = 0.75, 1.615
    s = summary(r, {"rail_x": 0.75, "seat_y": 1.6155})
    assert leader_switches(r) == 4 == s["leader_switches"]
    assert s["time_at_limit_1_s"] == pytest.approx(0.003)
    assert s["target_miss_mm"] == pytest.approx(0.5) and s["targets_hit"]


def test_time_to_reach():
    r = rows(5, 3, y=[1.0, 1.1, 1.2, 1.35, 1.4])
    assert time_to_reach(r, "y", 0.3) == pytest.approx(0.003)
    assert time_to_reach(r, "y", 1.0) == math.inf
