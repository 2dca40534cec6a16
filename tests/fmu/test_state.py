"""FMU state: get state, simulate 1 s, set state, simulate the same 1 s -> bit-identical outputs.

For every FMU alone and for the whole system (the three FMUs coupled Jacobi-style as fmpy's
SSP master does), also through serialize/deserialize into a fresh instance that was
initialised with the default parameters: hidden state (drive integrators, held reference,
active set and stop locks, the controller's path parameter, leader, latched start pose and
step count, the joystick's profile and start time) and the parameters must all travel in
the state.
"""
from __future__ import annotations

import math

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from wallmo.system import fmu_build
from wallmo.system.ssp import format as ssp_module
from wallmo.control.strategies import STRATEGIES

H = 1e-3
STEPS = 1000            # 1 s
WARM = 100              # steps before the state is taken


class Instance:
    """One FMU instance under a minimal master: typed set/get by variable name."""

    def __init__(self, path, unzip, name, start=None):
        self.md = read_model_description(str(path))
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=unzip,
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=0.0)
        for k, v in (start or {}).items():
            self.set(k, v)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        self.outputs = [v for v in self.md.modelVariables if v.causality == "output"]

    def set(self, name, value):
        v = self.vars[name]
        {"Real": self.fmu.setReal, "Integer": self.fmu.setInteger,
         "Boolean": self.fmu.setBoolean}[v.type]([v.valueReference], [value])

    def get_outputs(self) -> dict:
        out = {}
        for kind, getter in (("Real", self.fmu.getReal), ("Integer", self.fmu.getInteger),
                             ("Boolean", self.fmu.getBoolean)):
            vs = [v for v in self.outputs if v.type == kind]
            if vs:
                out.update(zip((v.name for v in vs), getter([v.valueReference for v in vs])))
        return out

    def free(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


@pytest.fixture
def instances(tmp_path):
    """Factory of initialised Instances (unzipped once per FMU); frees them afterwards."""
    made, unzipped = [], {}

    def make(path, start=None, name="i"):
        if path not in unzipped:
            unzipped[path] = extract(str(path), str(tmp_path / f"u{len(unzipped)}"))
        made.append(Instance(path, unzipped[path], name, start))
        return made[-1]

    yield make
    for inst in made:
        inst.free()


def _identical(a: list[dict], b: list[dict]) -> bool:
    """Bit-identical sequences of outputs (NaN equal to NaN at the same place)."""
    return len(a) == len(b) and all(
        x.keys() == y.keys() and all(
            x[k] == y[k] or (isinstance(x[k], float) and math.isnan(x[k]) and math.isnan(y[k])) for k in x)
        for x, y in zip(a, b))


# -- each FMU alone ------------------------------------------------------------

def plant_input(k: int) -> dict:
    """Speed references that saturate joint 1 and drive it into its upper end stop."""
    t = k * H
    return {"qd_ref1": 1.5 if 0.05 <= t < 0.6 else -0.2, "qd_ref2": 0.05 * math.sin(8 * t),
            "qd_ref3": -0.3 if t < 0.4 else 0.1}


def controller_input(core):
    """Lift stick and a plant that moves, with joint 1 flagged saturated in windows (so the
    paper strategy switches its leader)."""
    sc = core.operation.scenarios.get("lift")
    q0 = sc.q0

    def at(k: int) -> dict:
        t = k * H
        mode, alpha, knob = sc.profile.sample(t)
        qd = (0.3 * math.sin(5 * t), 0.2 * t, -0.1)
        q = tuple(q0[i] + 0.01 * math.sin(3 * t + i) for i in range(3))
        return {"mode": int(mode), "alpha": float(alpha), "knob": float(knob),
                **{f"q{i + 1}": q[i] for i in range(3)}, **{f"qd{i + 1}": qd[i] for i in range(3)},
                **{f"tau{i + 1}": 0.0 for i in range(3)},
                "sat1": (k // 40) % 2 == 1, "sat2": False, "sat3": (k // 70) % 3 == 2}
    return at


def _run(inst: Instance, k0: int, inputs) -> list[dict]:
    rows = []
    for k in range(k0, k0 + STEPS):
        for name, value in (inputs(k) if inputs else {}).items():
            inst.set(name, value)
        inst.fmu.doStep(k * H, H)
        rows.append(inst.get_outputs())
    return rows


CASES = [("WallMoPlant", None), *(("WallMoController", k) for k in sorted(STRATEGIES)), ("WallMoJoystick", None)]


@pytest.mark.parametrize("model, strategy", CASES, ids=[f"{m}-{STRATEGIES[k].name if k is not None else ''}".rstrip("-") for m, k in CASES])
def test_state_round_trip_of_each_fmu_is_bit_identical(built, instances, core, model, strategy):
    start, inputs = {
        "WallMoPlant": ({"payload": 130.0, "q1_0": 1.1, "h_int": 5e-4}, plant_input),
        "WallMoController": ({"strategy": strategy, "s_max_lift": 3.0}, controller_input(core)),
        "WallMoJoystick": ({"scenario": 1}, None),          # not the default (install)
    }[model]
    a = instances(built[model], start)
    for k in range(WARM):
        for name, value in (inputs(k) if inputs else {}).items():
            a.set(name, value)
        a.fmu.doStep(k * H, H)
    state = a.fmu.getFMUstate()
    blob = a.fmu.serializeFMUstate(state)
    at_state = a.get_outputs()
    first = _run(a, WARM, inputs)
    a.fmu.setFMUstate(state)
    assert a.get_outputs() == at_state
    assert _identical(_run(a, WARM, inputs), first)
    # into a fresh instance initialised with the defaults: the parameters travel too
    b = instances(built[model], name="fresh")
    b.fmu.setFMUstate(b.fmu.deSerializeFMUstate(blob))
    assert b.get_outputs() == at_state
    assert _identical(_run(b, WARM, inputs), first)
    # the run was not trivial: the outputs moved, and the hidden state mattered
    assert first[0] != first[-1]
    if model == "WallMoPlant":
        assert any(r["sat1"] for r in first) and any(r["stop1"] for r in first)
    if model == "WallMoController":
        assert len({r["s"] for r in first}) > 100              # the path parameter moved on


# -- the whole system ----------------------------------------------------------

def _system(instances, built, values):
    """The three FMUs initialised with the SSP parameter ``values``; their connections."""
    comps = {}
    for comp, model in ssp_module.COMPONENTS.items():
        start = {k.split(".", 1)[1]: v for k, v in values.items() if k.startswith(comp + ".")}
        comps[comp] = instances(built[model], start, comp)
    tables = {comp: fmu_build.variables(model) for comp, model in ssp_module.COMPONENTS.items()}
    return comps, fmu_build.connections(tables)


def _run_system(comps, conns, k0: int, n: int = STEPS) -> list[dict]:
    """n Jacobi steps from step k0, as fmpy's SSP master takes them (every input from the
    outputs at the start of the step); rows of every component's outputs after each step."""
    rows = []
    for k in range(k0, k0 + n):
        outs = {c: inst.get_outputs() for c, inst in comps.items()}
        for a, av, b, bv in conns:
            comps[b].set(bv, outs[a][av])
        for inst in comps.values():
            inst.fmu.doStep(k * H, H)
        rows.append({f"{c}.{n}": v for c, inst in comps.items() for n, v in inst.get_outputs().items()})
    return rows


def _system_round_trip(instances, built, values) -> list[dict]:
    """Run WARM steps, take every FMU's state, run on; go back (and into fresh instances) and
    check the same run follows bit for bit; the rows of the first run after the state."""
    comps, conns = _system(instances, built, values)
    _run_system(comps, conns, 0, WARM)
    states = {c: inst.fmu.getFMUstate() for c, inst in comps.items()}
    blobs = {c: comps[c].fmu.serializeFMUstate(s) for c, s in states.items()}
    first = _run_system(comps, conns, WARM)
    for c, inst in comps.items():
        inst.fmu.setFMUstate(states[c])
    assert _identical(_run_system(comps, conns, WARM), first)
    fresh, _ = _system(instances, built, {})
    for c, inst in fresh.items():
        inst.fmu.setFMUstate(inst.fmu.deSerializeFMUstate(blobs[c]))
    assert _identical(_run_system(fresh, conns, WARM), first)
    return first


@pytest.mark.parametrize("strategy", sorted(STRATEGIES), ids=[STRATEGIES[k].name for k in sorted(STRATEGIES)])
def test_state_round_trip_of_the_system_is_bit_identical(built, instances, strategy):
    """Lift at 3 m/s under each strategy (drives saturating, with the paper's law a joint
    leading), then the stick held on towards the end of the joint ranges."""
    values = ssp_module.scenario_values("lift")
    values["controller.strategy"] = strategy
    first = _system_round_trip(instances, built, values)
    assert first[0] != first[-1] and len({r["controller.s"] for r in first}) > 100


def test_state_round_trip_with_the_operator_in_the_loop(built, instances):
    """The operator's memory (the poses seen and strokes made over its reaction delay, its
    primitive) travels in the joystick's state: the run goes on through a change of primitive."""
    values = ssp_module.scenario_values("operator")
    values["controller.strategy"] = 2
    first = _system_round_trip(instances, built, values)
    assert {r["joystick.mode"] for r in first} == {1, 2}
    assert len({r["joystick.alpha"] for r in first}) > 100
