"""Each FMU alone under fmpy: simulate_fmu runs, outputs and state behave (bad inputs: test_errors.py)."""
from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
import fmpy.fmi2 as fmi2
from fmpy.fmi2 import FMU2Slave

from wallmo.system import fmu_build

H = 1e-3


class Logged:
    """An fmpy FMU2Slave (logging on by default) collecting the (status, message) pairs it logs."""

    def __init__(self, fmu_path, tmp_path, logging=True):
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
        self.fmu.instantiate(loggingOn=logging, callbacks=cb)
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


@pytest.mark.parametrize("model", tuple(fmu_build.SLAVES))
def test_initial_unknowns_are_what_initialisation_computes(built, logged, core, model):
    """Outputs declared exact keep their start value whatever the parameters; a changed parameter
    changes only the initial unknowns that declare it as a dependency."""
    md = read_model_description(str(built[model]))
    deps = fmu_build.initial_dependencies(model, core)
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


@pytest.mark.parametrize("model", tuple(fmu_build.SLAVES))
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
    sc = core.operation.scenarios.get("install")
    res = simulate_fmu(str(built["WallMoPlant"]), stop_time=0.5, output_interval=H)
    q = np.column_stack([res["q1"], res["q2"], res["q3"]])
    assert np.abs(q - np.array(sc.q0)).max() < 1e-9
    x0 = core.robot.kinematics.forward(sc.q0)
    assert np.abs(np.column_stack([res["x"], res["y"], res["theta"]]) - x0).max() < 1e-9
    assert not res["sat1"].any() and not res["stop2"].any()


def test_plant_parameters_and_start_values(built, core):
    md = read_model_description(str(built["WallMoPlant"]))
    start = {v.name: v.start for v in md.modelVariables}
    sc = core.operation.scenarios.get("install")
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
        prof = core.operation.scenarios.get(name).profile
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


@pytest.mark.parametrize("stop_time", [0.1, 1.0, 10.0])
@pytest.mark.parametrize("model", tuple(fmu_build.SLAVES))
@pytest.mark.parametrize("auto_step", [False, True], ids=["default-experiment", "auto-step"])
def test_each_fmu_alone_runs_at_fmpys_default_step(built, core, model, stop_time, auto_step):
    """simulate_fmu with nothing but a stop time steps at the FMU's DefaultExperiment step
    (1 ms), doubled until the run has at most 1000 steps (fmpy's rule: 1, 1 and 16 ms here); a
    tool that ignores it picks its own, as fmpy does for an FMU without one
    (fmpy.util.auto_interval(stop - start), here (stop - start) / 500: 0.2 ms, 2 ms and 20 ms,
    i.e. 1, 2 and 20 RK4 substeps of the plant's default h_int = 1 ms)."""
    if auto_step:
        step = stop_time / 500
    else:
        step = float(read_model_description(str(built[model])).defaultExperiment.stepSize)
        assert step == 1e-3
        while stop_time / step > 1000:
            step *= 2
    res = simulate_fmu(str(built[model]), stop_time=stop_time, output_interval=step if auto_step else None)
    n = round(stop_time / step)
    assert len(res) == n + 1 and np.allclose(np.diff(res["time"]), step, rtol=1e-9, atol=0)
    if model == "WallMoPlant":            # zero speed references: the drives hold the start pose
        q0 = core.operation.scenarios.get("install").q0
        for i in (1, 2, 3):
            assert np.abs(res[f"q{i}"] - q0[i - 1]).max() <= 1e-12
            assert np.abs(res[f"qd{i}"]).max() <= 1e-12
            assert not res[f"sat{i}"].any() and not res[f"stop{i}"].any()
    elif model == "WallMoController":     # zero inputs are no valid plant state: it holds
        for i in (1, 2, 3):
            assert (res[f"qd_ref{i}"] == 0.0).all()
    else:                                 # the install profile, held after its end (5.8 s)
        prof = core.operation.scenarios.get("install").profile
        want = np.array([prof.sample(t) for t in res["time"]])
        assert np.array_equal(res["mode"], want[:, 0].astype(int))
        assert np.abs(res["alpha"] - want[:, 1]).max() <= 1e-12
        assert np.abs(res["knob"] - want[:, 2]).max() <= 1e-12


def test_plant_alone_converges_first_order_in_the_communication_step(built):
    """The plant on its documented input at 0.25-2 ms (h_int 1 ms, so 0.25-0.75 ms are one
    substep of their own length): fmpy holds the input sampled at each step's start, an O(h)
    error, so the joints converge at order 1 (measured 1.00-1.03; the speeds, which saturate,
    1.0-1.8; theta = q1 + q3 - pi/2, whose first-order errors cancel here, 1.8)."""
    from wallmo.system.export.reference import input_array

    inp = input_array("WallMoPlant", built["WallMoPlant"])
    steps = (0.25e-3, 0.5e-3, 1e-3, 2e-3)
    res = {h: simulate_fmu(str(built["WallMoPlant"]), stop_time=1.0, output_interval=h, input=inp)[::round(2e-3 / h)]
           for h in steps}
    for f in ("q1", "q2", "q3"):
        diffs = [np.abs(res[a][f] - res[b][f]).max() for a, b in zip(steps[1:], steps[:-1])]
        orders = [math.log2(coarse / fine) for fine, coarse in zip(diffs, diffs[1:])]
        print(f"plant alone {f}: |y(2h) - y(h)| = {['%.3g' % d for d in diffs]}, orders {['%.3f' % p for p in orders]}")
        assert all(0.9 <= p <= 1.1 for p in orders), (f, orders)


def test_plant_setpoint_mode_is_a_documented_parameter_and_changes_the_drives(built, core):
    """setpoint_mode: Integer parameter 0 (held, the default) .. 1 (interpolated), described; the
    FMU run with 1 is the core plant interpolating its setpoint, and differs from the held one."""
    md = read_model_description(str(built["WallMoPlant"]))
    v = {x.name: x for x in md.modelVariables}["setpoint_mode"]
    assert (v.type, v.causality, v.variability, v.start) == ("Integer", "parameter", "fixed", "0")
    assert (v.min, v.max) == ("0", "1")
    assert "0 held" in v.description and "1 interpolated" in v.description
    runs = {}
    for mode in (0, 1):
        res = simulate_fmu(str(built["WallMoPlant"]), stop_time=0.05, output_interval=H,
                           start_values={"setpoint_mode": mode, "qd_ref3": 0.005})
        plant = core.robot.plant.Plant(core.operation.scenarios.get("install").q0, setpoint=mode)
        for _ in range(3):          # fmpy's result rows from t = 0, the input set from the start
            plant.step((0.0, 0.0, 0.005), H)
        assert res["q3"][3] == pytest.approx(plant.q[2], abs=1e-12)
        runs[mode] = res
    assert np.abs(runs[1]["q3"] - runs[0]["q3"]).max() > 1e-7
