"""Each FMU alone under fmpy: simulate_fmu runs, bad inputs are discarded with a message."""
from __future__ import annotations

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
import fmpy.fmi2 as fmi2
from fmpy.fmi2 import FMU2Slave

import build_fmus
from wallmo.controller import STRATEGIES

H = 1e-3


class Logged:
    """An fmpy FMU2Slave with logging on, collecting (status, message) pairs."""

    def __init__(self, fmu_path, tmp_path):
        self.md = read_model_description(str(fmu_path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.messages: list[tuple[int, str]] = []
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=extract(str(fmu_path), str(tmp_path / "x")),
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName="t")
        cb = fmi2.fmi2CallbackFunctions()
        cb.logger = fmi2.fmi2CallbackLoggerTYPE(self._log)
        cb.allocateMemory = fmi2.fmi2CallbackAllocateMemoryTYPE(fmi2.calloc)
        cb.freeMemory = fmi2.fmi2CallbackFreeMemoryTYPE(fmi2.free)
        self._callbacks = cb                     # keep the ctypes callbacks alive
        self.fmu.instantiate(loggingOn=True, callbacks=cb)
        self.fmu.setupExperiment(startTime=0.0)

    def _log(self, env, instance, status, category, message):
        self.messages.append((status, message.decode()))

    def init(self, **start):
        for name, value in start.items():
            self.set(name, value)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def set(self, name, value):
        kind = next(v.type for v in self.md.modelVariables if v.name == name)
        {"Real": self.fmu.setReal, "Integer": self.fmu.setInteger,
         "Boolean": self.fmu.setBoolean}[kind]([self.vr[name]], [value])

    def close(self):
        """Terminate (may fail after an error) and always free the instance."""
        try:
            self.fmu.terminate()
        except FMICallException:
            pass
        self.fmu.freeInstance()

    def real(self, *names):
        return self.fmu.getReal([self.vr[n] for n in names])


@pytest.fixture
def logged(tmp_path):
    """Factory of Logged FMUs; frees them afterwards."""
    made = []

    def make(path):
        obj = Logged(path, tmp_path / str(len(made)))
        made.append(obj)
        return obj

    yield make
    for obj in made:
        obj.close()


def _perturbed(v):
    """A value of parameter ``v`` (fmpy ModelVariable) other than its start, inside its range."""
    if v.type == "Integer":       # never 0: the joystick's scenario 0 needs a profile file
        return max(k for k in range(int(v.min), int(v.max) + 1) if k not in (int(v.start), 0))
    start, lo, hi = float(v.start), float(v.min or 0.0), float(v.max) if v.max else 2 * float(v.start) + 1
    return start + 0.5 * (hi - start) if hi > start else start - 0.5 * (start - lo)


def _outputs_after_init(logged, path, start):
    f = logged(path)
    f.init(**start)
    get = {"Real": f.fmu.getReal, "Integer": f.fmu.getInteger, "Boolean": f.fmu.getBoolean}
    out = {v.name: get[v.type]([v.valueReference])[0] for v in f.md.modelVariables if v.causality == "output"}
    assert not [m for status, m in f.messages if status >= 2], f.messages
    return out


@pytest.mark.parametrize("model", tuple(build_fmus.SLAVES))
def test_initial_unknowns_are_what_initialisation_computes(built, logged, core, model):
    """Outputs declared exact keep their start value whatever the parameters; a changed parameter
    changes only the initial unknowns that declare it as a dependency."""
    md = read_model_description(str(built[model]))
    deps = build_fmus.initial_dependencies(model, core)
    params = [v for v in md.modelVariables if v.causality == "parameter" and v.type in ("Real", "Integer")]
    base = _outputs_after_init(logged, built[model], {})
    starts = {v.name: v.start for v in md.modelVariables if v.causality == "output"}
    changed_any = set()
    for p in params:
        out = _outputs_after_init(logged, built[model], {p.name: _perturbed(p)})
        changed = {k for k in out if out[k] != base[k]}
        assert all(p.name in deps.get(k, ()) for k in changed), (p.name, changed)
        changed_any |= changed
        for k, value in out.items():
            if k not in deps:
                want = {"Real": float, "Integer": int, "Boolean": lambda x: x == "true"}[
                    next(v.type for v in md.modelVariables if v.name == k)](starts[k])
                assert value == want, k
    if model == "WallMoPlant":                     # the start pose and payload show in the outputs
        assert {"q1", "q2", "q3", "x", "y", "theta", "tau1", "tau2", "tau3"} <= changed_any


@pytest.mark.parametrize("model", tuple(build_fmus.SLAVES))
def test_outputs_change_only_in_do_step(built, logged, model):
    """ModelStructure says no output depends directly on an input (dependencies=""): setting
    every input leaves the outputs as they were until the next doStep."""
    md = read_model_description(str(built[model]))
    f = logged(built[model])
    f.init()
    f.fmu.doStep(0.0, H)
    names = [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    before = f.real(*names)
    for v in md.modelVariables:
        if v.causality == "input":
            f.set(v.name, {"Real": 0.3, "Integer": 1, "Boolean": True}[v.type])
    assert f.real(*names) == before


def test_plant_holds_its_pose_with_zero_reference(built, core):
    sc = core.scenarios.get("install")
    res = simulate_fmu(str(built["WallMoPlant"]), stop_time=0.5, output_interval=H)
    q = np.column_stack([res["q1"], res["q2"], res["q3"]])
    assert np.abs(q - np.array(sc.q0)).max() < 1e-9
    x0 = core.kinematics.forward(sc.q0)
    assert np.abs(np.column_stack([res["x"], res["y"], res["theta"]]) - x0).max() < 1e-9
    assert not res["sat1"].any() and not res["stop2"].any()


def test_plant_parameters_and_start_values(built, core):
    md = read_model_description(str(built["WallMoPlant"]))
    start = {v.name: v.start for v in md.modelVariables}
    sc = core.scenarios.get("install")
    assert [float(start[f"q{i}_0"]) for i in (1, 2, 3)] == list(sc.q0)
    assert all(start[f"q{i}"] is None for i in (1, 2, 3))            # computed at initialisation
    q0 = (1.1, 0.8, 0.4708)
    res = simulate_fmu(str(built["WallMoPlant"]), stop_time=0.05, output_interval=H,
                       start_values={"q1_0": q0[0], "q2_0": q0[1], "q3_0": q0[2], "payload": 130.0})
    assert abs(res["q2"][0] - 0.8) < 1e-12 and abs(res["q2"][-1] - 0.8) < 1e-9


def test_plant_follows_a_speed_reference(built):
    res = simulate_fmu(str(built["WallMoPlant"]), stop_time=0.3, output_interval=H,
                       start_values={"qd_ref2": 0.05})
    assert res["qd2"][-1] == pytest.approx(0.05, rel=1e-3)
    assert res["q2"][-1] > res["q2"][0] + 0.01


def test_joystick_plays_its_profile(built, core):
    for scenario, name in ((4, "install"), (1, "lift")):
        prof = core.scenarios.get(name).profile
        res = simulate_fmu(str(built["WallMoJoystick"]), stop_time=min(prof.end_time, 3.0),
                           output_interval=0.01, start_values={"scenario": scenario})
        want = np.array([prof.sample(t) for t in res["time"]])
        assert np.array_equal(res["mode"], want[:, 0].astype(int))
        assert np.abs(res["alpha"] - want[:, 1]).max() < 1e-12
        assert np.abs(res["knob"] - want[:, 2]).max() < 1e-12


def test_controller_with_constant_valid_inputs(built):
    q = {"q1": 1.1, "q2": 0.8, "q3": 0.4708}
    res = simulate_fmu(str(built["WallMoController"]), stop_time=0.05, output_interval=H,
                       start_values={"mode": 3, "alpha": 0.5, "knob": 1.0, **q})
    assert res["qd_ref1"][0] == 0.0 and res["s"][0] == 0.0     # holds before its first valid step
    assert np.all(np.isfinite(res["qd_ref2"]))
    assert res["s_dot"][-1] == pytest.approx(0.5 * 0.05)        # alpha * knob * s_max_lift (install)
    assert abs(res["qd_ref2"][-1]) > 0 and (res["lead"] == 0).all()


def test_controller_holds_on_zero_inputs(built):
    res = simulate_fmu(str(built["WallMoController"]), stop_time=0.02, output_interval=H)
    for i in (1, 2, 3):
        assert (res[f"qd_ref{i}"] == 0.0).all()


@pytest.mark.parametrize("name, value, text", [
    ("alpha", 1.5, "alpha = 1.5 is outside the allowed range [-1, 1]"),
    ("knob", -0.1, "knob = -0.1 is outside the allowed range [0, 1]"),
    ("mode", 7, "mode = 7 is outside the allowed range [0, 3]"),
    ("q2", float("nan"), "q2 = nan m is not a finite number"),
])
def test_controller_discards_a_bad_input_and_says_why(built, logged, name, value, text):
    c = logged(built["WallMoController"])
    c.init()
    c.fmu.doStep(0.0, H)
    c.set(name, value)
    with pytest.raises(FMICallException) as e:
        c.fmu.doStep(H, H)
    assert e.value.status == 2                                  # fmi2Discard
    assert any(status == 3 and text in msg for status, msg in c.messages), c.messages


def test_plant_discards_a_non_finite_reference(built, logged):
    p = logged(built["WallMoPlant"])
    p.init()
    p.set("qd_ref1", float("inf"))
    with pytest.raises(FMICallException) as e:
        p.fmu.doStep(0.0, H)
    assert e.value.status == 2
    assert any("qd_ref1 = inf rad/s is not a finite number" in m for _, m in p.messages)


@pytest.mark.parametrize("model, start, text", [
    ("WallMoPlant", {"payload": 200.0}, "payload = 200.0 kg is outside the allowed range [40, 130] kg"),
    ("WallMoPlant", {"h_int": 0.0}, "h_int = 0.0 s must be a finite step > 0 s"),
    ("WallMoPlant", {"q2_0": 0.5}, "q2_0 = 0.5 m is outside the allowed range [0.702, 1.202] m"),
    ("WallMoController", {"strategy": max(STRATEGIES) + 1},
     f"strategy = {max(STRATEGIES) + 1} is outside the allowed range [0, {max(STRATEGIES)}]"),
    ("WallMoJoystick", {"scenario": 0}, "scenario = 0 needs profile_file"),
])
def test_bad_parameter_is_logged_and_every_step_discarded(built, logged, model, start, text):
    # pythonfmu 0.7.0 turns an exception into fmi2Fatal and then double-frees in
    # fmi2FreeInstance (host segfault), so the slaves never raise: init succeeds,
    # the error is logged, and do_step returns fmi2Discard.
    f = logged(built[model])
    f.init(**start)
    assert any(status == 3 and text in m for status, m in f.messages), f.messages
    for _ in range(2):
        with pytest.raises(FMICallException) as e:
            f.fmu.doStep(0.0, H)
        assert e.value.status == 2
    assert any("initialisation failed: " + text in m for _, m in f.messages)
