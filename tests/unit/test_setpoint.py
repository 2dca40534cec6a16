"""The drives' setpoint modes (wallmo.robot.drives.SETPOINT_MODES): held (the paper's) and interpolated."""
from __future__ import annotations

import numpy as np
import pytest

from wallmo.robot import drives
from wallmo.robot.plant import Plant
from wallmo.operation.scenarios import LIFT_Q0, get
from wallmo.simulation import simulate

H = 1e-3


def test_modes_by_id_and_name():
    assert drives.setpoint_mode(0) is drives.setpoint_mode("held") is drives.HeldSetpoint
    assert drives.setpoint_mode(1) is drives.setpoint_mode("interpolated") is drives.InterpolatedSetpoint
    assert drives.HELD == 0
    for bad in (2, -1, True, "linear", 1.0):
        with pytest.raises(ValueError, match="0 \\(held\\), 1 \\(interpolated\\)"):
            drives.setpoint_mode(bad)
    with pytest.raises(ValueError, match="setpoint mode"):
        Plant(LIFT_Q0, setpoint=2)
    with pytest.raises(ValueError, match="setpoint_mode = 3"):
        get("lift", setpoint_mode=3)


def test_interpolated_reference_goes_from_the_previous_setpoint_to_the_new_one():
    at = drives.InterpolatedSetpoint.at
    assert at((0.0, 1.0, 2.0), (1.0, 3.0, -2.0), 0.0) == (0.0, 1.0, 2.0)
    assert at((0.0, 1.0, 2.0), (1.0, 3.0, -2.0), 0.5) == (0.5, 2.0, 0.0)
    assert at((0.0, 1.0, 2.0), (1.0, 3.0, -2.0), 1.0) == (1.0, 3.0, -2.0)
    assert drives.HeldSetpoint.at((0.0, 1.0, 2.0), (1.0, 3.0, -2.0), 0.0) == (1.0, 3.0, -2.0)


@pytest.mark.parametrize("mode", sorted(drives.SETPOINT_MODES))
def test_substep_references_are_those_at_each_substeps_start_middle_and_end(mode):
    """The plant takes each substep's three references in one call: they are ``at`` of the
    fractions j/n, (j + 1/2)/n and (j + 1)/n, bit for bit."""
    cls = drives.SETPOINT_MODES[mode]
    r_prev, r = (0.1, -0.3, 0.7), (0.4, 0.2, -1.1)
    for n in (1, 3, 7):
        want = [(cls.at(r_prev, r, j / n), cls.at(r_prev, r, (j + 0.5) / n), cls.at(r_prev, r, (j + 1) / n))
                for j in range(n)]
        assert list(cls.substep_refs(r_prev, r, n)) == want


def test_a_setpoint_step_is_ramped_over_the_step_by_an_interpolating_drive():
    """From rest, one step with joint 3's setpoint 0 -> 0.02 rad/s: the held drive follows r from
    the step's start, the interpolating one a ramp to r, so its joint gets less far and less fast
    (measured 7.5e-6 against 1.05e-5 rad; both drives' D feedforward is the same D r / h)."""
    moved, speed = {}, {}
    for mode in drives.SETPOINT_MODES:
        p = Plant(LIFT_Q0, payload=90.0, h_int=0.1e-3, setpoint=mode)
        p.step((0.0, 0.0, 0.02), H)
        moved[mode], speed[mode] = p.q[2] - LIFT_Q0[2], p.qd[2]
    assert 0.0 < moved[1] < 0.85 * moved[0]
    assert 0.0 < speed[1] < speed[0]


def test_held_is_the_default_and_unchanged():
    a = simulate("lift", "robust")
    b = simulate("lift", "robust", setpoint_mode=0)
    for f in a.dtype.names:
        assert np.array_equal(a[f], b[f]), f


def test_interpolating_drives_report_the_effort_they_give():
    """Robust's Lift at 90 kg: with the held setpoint the effort ramps inside each step to its peak
    at the step's end, the sample the controller sees; the interpolating drive's effort is nearly
    flat in the step.  Measured as the gap between the sampled effort of joint 1 and the mean
    effort that moved the arm (inverse dynamics of the motion) while robust accelerates."""
    from wallmo.system.studies.study import effort_use

    gap = {}
    for mode in drives.SETPOINT_MODES:
        d = simulate("lift", "robust", payload=90.0, s_max=4.32, ramp=0.02, stop_time=0.3, setpoint_mode=mode)
        use = effort_use(d, 90.0)
        gap[mode] = use["sampled"] - use["delivered"]
    assert gap[0] > 0.03            # measured 0.041
    assert abs(gap[1]) < 0.01       # measured in the report
