"""Every bad FMU input and parameter gives fmi2Error with a message naming variable, value and range.

pythonfmu 0.7.0 alone can only return fmi2Discard (do_step returned False) or
fmi2Fatal (an exception); the FMUs' FMI front end (fmus/common/wallmo_fmi2_status.c)
returns fmi2Error for a call during which the slave logged an error.  The messages
reach the master's logger even when it instantiated without logging, and an FMU
that reported an error restores or resets into a working state.
"""
from __future__ import annotations

import math

import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException

from .test_fmus_alone import Logged

H = 1e-3
ERROR, FATAL = 3, 4


@pytest.fixture
def fmu(built, tmp_path):
    """Factory of Logged FMUs (logging off unless asked: messages must arrive anyway)."""
    made = []

    def make(model, logging=False):
        obj = Logged(built[model], tmp_path / f"{model}{len(made)}", logging=logging)
        made.append(obj)
        return obj

    yield make
    for obj in made:
        obj.close()


def error_with(f, call, text):
    """``call`` fails with fmi2Error (not Discard, not Fatal) and logs ``text`` as an error."""
    f.messages.clear()
    with pytest.raises(FMICallException) as e:
        call()
    assert e.value.status == ERROR, (e.value, f.messages)
    assert any(status == ERROR and text in msg for status, msg in f.messages), f.messages


def real_inputs(path):
    return [v.name for v in read_model_description(str(path)).modelVariables
            if v.causality == "input" and v.type == "Real"]


START = {"mode": 3, "alpha": 0.5, "knob": 1.0, "q1": 1.1, "q2": 0.8, "q3": 0.4708}


@pytest.mark.parametrize("model", ["WallMoPlant", "WallMoController"])
def test_non_finite_inputs_give_error_and_leave_the_fmu_as_it_was(built, fmu, model):
    f = fmu(model)
    good = START if model == "WallMoController" else {}
    f.init(**good)
    f.fmu.doStep(0.0, H)
    saved = f.fmu.getFMUstate()
    names = real_inputs(built[model])
    assert len(names) == (3 if model == "WallMoPlant" else 11)
    outputs = [v.name for v in f.md.modelVariables if v.causality == "output" and v.type == "Real"]
    before = f.real(*outputs)
    for name in names:
        ok = good.get(name, 0.0)
        unit = next(v.unit for v in f.md.modelVariables if v.name == name)
        for bad in (math.nan, math.inf, -math.inf):
            f.set(name, bad)
            text = f"{name} = {bad!r}{' ' + unit if unit and unit != '1' else ''} is not a finite number"
            error_with(f, lambda: f.fmu.doStep(H, H), text)
            assert f.real(*outputs) == before            # nothing advanced
            f.fmu.setFMUstate(saved)                     # FMI 2: after fmi2Error, restore or reset
            f.set(name, ok)
    f.fmu.doStep(H, H)                                   # and it works again


@pytest.mark.parametrize("name, value, text", [
    ("alpha", 1.5, "alpha = 1.5 is outside the allowed range [-1, 1]"),
    ("alpha", -1.01, "alpha = -1.01 is outside the allowed range [-1, 1]"),
    ("knob", -0.1, "knob = -0.1 is outside the allowed range [0, 1]"),
    ("knob", 1.2, "knob = 1.2 is outside the allowed range [0, 1]"),
    ("mode", 7, "mode = 7 is outside the allowed range [0, 3]"),
    ("mode", -1, "mode = -1 is outside the allowed range [0, 3]"),
])
def test_joystick_inputs_out_of_range_give_error(fmu, name, value, text):
    c = fmu("WallMoController")
    c.init(**START)
    c.fmu.doStep(0.0, H)
    c.set(name, value)
    error_with(c, lambda: c.fmu.doStep(H, H), text)


@pytest.mark.parametrize("model, start, text", [
    ("WallMoPlant", {"payload": 0.0}, "payload = 0.0 kg is outside the allowed range [40, 130] kg"),
    ("WallMoPlant", {"payload": -5.0}, "payload = -5.0 kg is outside the allowed range [40, 130] kg"),
    ("WallMoPlant", {"payload": 200.0}, "payload = 200.0 kg is outside the allowed range [40, 130] kg"),
    ("WallMoPlant", {"payload": math.nan}, "payload = nan kg is not a finite number"),
    ("WallMoPlant", {"q1_0": 2.0}, "q1_0 = 2.0 rad is outside the allowed range [-0.1016, 1.3216] rad"),
    ("WallMoPlant", {"q2_0": 0.5}, "q2_0 = 0.5 m is outside the allowed range [0.702, 1.202] m"),
    ("WallMoPlant", {"q3_0": -0.1}, "q3_0 = -0.1 rad is outside the allowed range [0, 1.5708] rad"),
    ("WallMoPlant", {"q1_0": 0.0, "q2_0": 1.2, "q3_0": 1.5, "payload": 130.0},
     "start pose (0 rad, 1.2 m, 1.5 rad) cannot be held with a 130 kg payload: the q1 drive needs"),
    ("WallMoPlant", {"h_int": 0.0}, "h_int = 0.0 s is outside the allowed range [1e-06, 0.002] s"),
    ("WallMoPlant", {"h_int": 5e-3}, "h_int = 0.005 s is outside the allowed range [1e-06, 0.002] s"),
    ("WallMoController", {"strategy": 9}, "strategy = 9 is outside the allowed range [0, "),
    ("WallMoController", {"s_max_lift": -1.0}, "s_max_lift = -1.0 m/s is outside the allowed range [0, inf] m/s"),
    ("WallMoController", {"Kp_theta": math.inf}, "Kp_theta = inf 1/s is not a finite number"),
    ("WallMoJoystick", {"scenario": 9}, "scenario = 9 is outside the allowed range [0, 5]"),
    ("WallMoJoystick", {"scenario": 0}, "scenario = 0 needs profile_file"),
])
def test_bad_parameter_gives_error_at_initialisation_and_the_error_state(fmu, model, start, text):
    """After the fmi2Error the FMU is in the error state: it refuses to step until reset."""
    f = fmu(model)
    for name, value in start.items():
        f.set(name, value)
    f.fmu.enterInitializationMode()
    error_with(f, f.fmu.exitInitializationMode, text)
    for k in range(2):
        error_with(f, lambda: f.fmu.doStep(k * H, H), "fmi2DoStep is not allowed in state error")


def test_bad_profile_file_gives_error_with_file_and_line(fmu, tmp_path):
    bad = tmp_path / "stick.csv"
    bad.write_text("time,mode,alpha,knob\n0,3,0,1\n0.001,3,1,1\n")
    j = fmu("WallMoJoystick")
    j.fmu.setInteger([j.vr["scenario"]], [0])
    j.fmu.setString([j.vr["profile_file"]], [str(bad)])
    j.fmu.enterInitializationMode()
    error_with(j, j.fmu.exitInitializationMode, f"{bad}:3: alpha jumps from 0.0 to 1.0")
    missing = tmp_path / "100%_missing.csv"
    j2 = fmu("WallMoJoystick")
    j2.fmu.setInteger([j2.vr["scenario"]], [0])
    j2.fmu.setString([j2.vr["profile_file"]], [str(missing)])
    j2.fmu.enterInitializationMode()
    # the front end doubles '%' for masters that format the message; fmpy prints it as passed
    error_with(j2, j2.fmu.exitInitializationMode, f"{str(missing).replace('%', '%%')}: cannot read")


@pytest.mark.parametrize("t, h, text", [
    (0.0, 0.0, "communication step t = 0.0 s, h = 0.0 s: need finite t and h > 0 s"),
    (0.0, -1e-3, "h = -0.001 s: need finite t and h > 0 s"),
    (0.0, math.nan, "h = nan s: need finite t and h > 0 s"),
    # the front end refuses a point that does not continue the last step (here the start, 0 s)
    (math.inf, 1e-3, "fmi2DoStep: currentCommunicationPoint = inf s, but the last step ended at 0 s"),
])
@pytest.mark.parametrize("model", ["WallMoPlant", "WallMoController", "WallMoJoystick"])
def test_bad_communication_step_gives_error(fmu, model, t, h, text):
    f = fmu(model)
    f.init()
    error_with(f, lambda: f.fmu.doStep(t, h), text)


def test_plant_takes_a_communication_step_shorter_than_its_internal_step(fmu):
    """h_int bounds the internal step: a shorter communication step is one substep of its own length."""
    p = fmu("WallMoPlant")
    p.init(h_int=1e-3, qd_ref2=0.05)
    t = 0.0
    for h in (0.5e-3, 1e-4, 0.75e-3, 2e-3):
        p.fmu.doStep(t, h)
        t += h
    assert not [m for status, m in p.messages if status >= 2]
    assert p.real("qd2")[0] > 0.0


def test_plant_refuses_a_step_it_would_take_too_long_to_integrate(fmu, core):
    p = fmu("WallMoPlant")
    p.init()
    limit = core.robot.plant.MAX_SUBSTEPS
    error_with(p, lambda: p.fmu.doStep(0.0, 1e3), "needs 1e+06 RK4 substeps of at most h_int = 0.001 s; "
               f"the plant takes at most MAX_SUBSTEPS = {limit} per step (h <= {limit * 1e-3:g} s)")
    p.fmu.reset()                                       # FMI 2: reset after fmi2Error
    p.init()
    p.fmu.doStep(0.0, limit * 1e-3)                     # the longest step it takes
    error_with(p, lambda: p.fmu.doStep(limit * 1e-3, 1e300),   # from where the last step ended
               "needs 1e+303 RK4 substeps")                  # no overflow


def test_errors_reach_the_logger_with_logging_off_and_on(fmu):
    quiet, chatty = fmu("WallMoController"), fmu("WallMoController", logging=True)
    for f in (quiet, chatty):
        f.init(**START)
        f.fmu.doStep(0.0, H)
        f.set("knob", 3.0)
        error_with(f, lambda: f.fmu.doStep(H, H), "knob = 3.0 is outside the allowed range [0, 1]")


def test_reset_after_an_error_gives_the_initial_state(fmu):
    c = fmu("WallMoController")
    c.init(**START)
    for k in range(20):
        c.fmu.doStep(k * H, H)
    c.set("alpha", 2.0)
    error_with(c, lambda: c.fmu.doStep(20 * H, H), "alpha = 2.0")
    c.fmu.reset()
    c.init(**START)
    c.fmu.doStep(0.0, H)
    assert c.real("s", "s_dot", "qd_ref1") == [0.0, 0.0, 0.0]      # first step holds, as new


def test_simulate_fmu_reports_error_not_fatal(built, capfd):
    with pytest.raises(FMICallException) as e:
        simulate_fmu(str(built["WallMoPlant"]), stop_time=0.01, output_interval=H,
                     start_values={"payload": 10.0})
    assert e.value.status == ERROR and "fmi2ExitInitializationMode" in str(e.value)
    assert "payload = 10.0 kg is outside the allowed range [40, 130] kg" in capfd.readouterr().out
