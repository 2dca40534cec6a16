"""The install with an operator in the loop (scenario ``operator``) on the SSP under fmpy at 1 ms.

Goal: at the full stick speeds and with the robust strategy the panel reaches both rails
within 1.5 mm and 1 mrad at 40, 90 and 130 kg in at most half the open-loop install's time,
with no end stop and at most 0.5 mm off the path.  Nominal and the paper's law run under
the same operator (their figures are in docs/results.md).
"""
from __future__ import annotations

import numpy as np
import pytest

from wallmo.operation import scenarios
from wallmo import simulation
from wallmo.system.masters.run import run_fmpy
from wallmo.system.studies.study import PATH_ERROR_STRETCH_MM

PAYLOADS = (40.0, 90.0, 130.0)


@pytest.fixture(scope="module")
def runs(built):
    cache = {}

    def get(payload, strategy="robust"):
        if (payload, strategy) not in cache:
            cache[(payload, strategy)] = run_fmpy(built["ssp"], "operator", strategy, payload=payload)
        return cache[(payload, strategy)]
    return get


@pytest.mark.parametrize("payload", PAYLOADS)
def test_operator_seats_the_panel_in_half_the_open_loop_time(runs, payload):
    run = runs(payload)
    s = run.summary
    half = scenarios.get("install").stop_time / 2
    assert run.stop_time <= half + 1e-3                  # the run itself ends at half the open loop
    assert s["targets_hit"], (s["target_miss_mm"], s["final_theta_mrad"])
    assert s["target_miss_mm"] <= 1.5 and abs(s["final_theta_mrad"]) <= 1.0
    assert s["seated_s"] < run.stop_time
    assert s["max_path_error_mm"] <= PATH_ERROR_STRETCH_MM
    assert all(s[f"end_stop_{i}_s"] == 0 for i in (1, 2, 3))
    # every primitive was worked, in order, and the operator let go at the end
    modes = run.data["mode"]
    order = [int(m) for i, m in enumerate(modes) if i == 0 or m != modes[i - 1]]
    assert order == [1, 2, 3, 0]


@pytest.mark.parametrize("payload", PAYLOADS)
def test_operator_joystick_is_the_core_simulation(runs, payload):
    # The joystick FMU and the core's operator see the same poses at the same times. The
    # co-simulation's time adds up steps where the simulation multiplies them; the robust
    # strategy amplifies those last bits where drives saturate (measured up to 6e-8 rad at
    # 130 kg, 1e-13 at 40 and 90 kg).
    data = runs(payload).data
    ref = simulation.simulate("operator", "robust", payload=payload)[1:]
    assert np.array_equal(data["mode"], ref["mode"])
    for f in ("x", "y", "theta", "q1", "q2", "q3", "alpha"):
        np.testing.assert_allclose(data[f], ref[f], rtol=0, atol=1e-6, err_msg=f)


@pytest.mark.parametrize("strategy", ["nominal", "paper"])
def test_operator_under_the_other_strategies_runs(runs, strategy):
    # reported in docs/results.md: where drives saturate these strategies leave the panel
    # behind its reference, and the operator may not finish; the runs themselves are sound
    run = runs(90.0, strategy)
    assert run.summary["nan_values"] == 0
    assert run.data["mode"][0] == 1
