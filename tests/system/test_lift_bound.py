"""Robust's Lift up on the SSP under fmpy against the time-optimal bounds, 40-130 kg.

The bounds (wallmo.system.studies.time_optimal) use the same torque limits and dynamics as the
plant; the safe bound also requires that the arm can stop at the end of the joint-limit
guard's segment.  No controller keeping the panel on its path can beat either: a ratio
below 1 means a wrong bound or a plant that breaks its limits.  How close robust comes is
reported in docs/results.md (the goal of 1.05x against the safe bound is not met yet).
"""
from __future__ import annotations

import pytest

from wallmo.system.studies.cases import BOUND_PAYLOADS, BOUND_SPEED, StudyCase
from wallmo.system.studies import study as system_study
from wallmo.system.masters.run import run_fmpy


@pytest.mark.parametrize("payload", BOUND_PAYLOADS)
def test_robust_lift_is_no_faster_than_the_safe_bound(built, payload):
    case = StudyCase("lift", 1, BOUND_SPEED, payload)
    b = system_study.time_optimal_bounds([payload])[payload]
    row = system_study.evaluate(case, run_fmpy(built["ssp"], "lift", "robust",
                                               **case.params(b["free"])).data, b)
    assert b["safe"] >= b["free"]
    assert 1.0 <= row["time_ratio_safe"] <= row["time_ratio"]
    assert row["path_error_mm"] <= system_study.PATH_ERROR_STRETCH_MM
    assert row["end_stop_s"] == 0
