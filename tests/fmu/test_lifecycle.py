"""FMU lifecycle: instances in one process do not interfere, fmi2Reset gives the initial
state back, and instantiating and freeing an FMU 1000 times does not grow memory."""
from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

H = 1e-3
STEPS = 120

#: Per model: three configurations (parameters, inputs as a function of step k).
CONFIGS = {
    "WallMoPlant": [
        ({}, lambda k: {"qd_ref2": 0.05}),
        ({"payload": 130.0, "q1_0": 1.1, "q2_0": 0.8, "q3_0": 0.4708}, lambda k: {"qd_ref1": 0.02 * (k % 7)}),
        ({"payload": 40.0, "h_int": 0.5e-3}, lambda k: {"qd_ref3": -0.1, "qd_ref2": 0.01}),
    ],
    "WallMoController": [
        ({"strategy": 0}, lambda k: {"mode": 3, "alpha": min(1.0, k / 50), "knob": 1.0,
                                     "q1": 1.1, "q2": 0.8, "q3": 0.4708}),
        ({"strategy": 1, "s_max_lift": 3.0}, lambda k: {"mode": 3, "alpha": min(1.0, k / 30), "knob": 0.7,
                                                        "q1": 1.1, "q2": 0.8 + 1e-4 * k, "q3": 0.4708,
                                                        "sat1": k > 40}),
        ({"strategy": 2}, lambda k: {"mode": 1, "alpha": -min(1.0, k / 40), "knob": 1.0,
                                     "q1": 1.0, "q2": 0.8, "q3": 0.7108}),
    ],
    "WallMoJoystick": [({"scenario": 1}, lambda k: {}), ({"scenario": 4}, lambda k: {}),
                       ({"scenario": 3}, lambda k: {})],
}


class Instance:
    """One fmpy instance of an FMU, configured and stepped by name."""

    def __init__(self, path, unzipped, name, params):
        self.md = read_model_description(str(path))
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=unzipped,
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate()
        self.init(params)

    def init(self, params):
        self.fmu.setupExperiment(startTime=0.0)
        self.set(params)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def set(self, values):
        for name, value in values.items():
            v = self.vars[name]
            {"Real": self.fmu.setReal, "Integer": self.fmu.setInteger,
             "Boolean": self.fmu.setBoolean}[v.type]([v.valueReference], [value])

    def outputs(self):
        out = []
        for v in self.md.modelVariables:
            if v.causality == "output":
                get = {"Real": self.fmu.getReal, "Integer": self.fmu.getInteger,
                       "Boolean": self.fmu.getBoolean}[v.type]
                out.append(get([v.valueReference])[0])
        return out

    def step(self, k, inputs):
        self.set(inputs(k))
        self.fmu.doStep(k * H, H)
        return self.outputs()

    def free(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


@pytest.fixture(scope="module")
def unzipped(built, tmp_path_factory):
    return {m: extract(str(built[m]), str(tmp_path_factory.mktemp(m))) for m in CONFIGS}


@pytest.mark.parametrize("model", list(CONFIGS))
def test_several_instances_in_one_process_do_not_interfere(built, unzipped, model):
    alone = []
    for n, (params, inputs) in enumerate(CONFIGS[model]):
        inst = Instance(built[model], unzipped[model], f"solo{n}", params)
        alone.append([inst.step(k, inputs) for k in range(STEPS)])
        inst.free()
    together = [Instance(built[model], unzipped[model], f"inst{n}", params)
                for n, (params, _) in enumerate(CONFIGS[model])]
    traces = [[] for _ in together]
    for k in range(STEPS):
        for n, inst in enumerate(together):              # interleaved, step by step
            traces[n].append(inst.step(k, CONFIGS[model][n][1]))
    for inst in together:
        inst.free()
    for n in range(len(together)):
        assert traces[n] == alone[n], f"{model} instance {n} differs when run beside the others"
    assert alone[0] != alone[1] != alone[2]              # the configurations really differ


@pytest.mark.parametrize("model", list(CONFIGS))
def test_reset_returns_the_initial_state(built, unzipped, model):
    params, inputs = CONFIGS[model][1]
    fresh = Instance(built[model], unzipped[model], "fresh", {})
    start_outputs = fresh.outputs()                      # a new instance, initialised with defaults
    fresh.free()
    inst = Instance(built[model], unzipped[model], "r", params)
    first = [inst.step(k, inputs) for k in range(STEPS)]
    inst.fmu.reset()
    inst.init({})
    assert inst.outputs() == start_outputs               # defaults again, nothing of the run left
    inst.fmu.reset()
    inst.init(params)
    again = [inst.step(k, inputs) for k in range(STEPS)]
    inst.free()
    assert again == first


CYCLES_SCRIPT = textwrap.dedent("""
    import json, os, sys
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    def memory():
        fields = dict(line.split(":", 1) for line in open("/proc/self/status"))
        return {k: int(fields[k].split()[0]) for k in ("VmRSS", "VmHWM")}    # kB

    path, n = sys.argv[1], int(sys.argv[2])
    md = read_model_description(path)
    unzipped = extract(path)

    def cycle():
        f = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, instanceName="c",
                      modelIdentifier=md.coSimulation.modelIdentifier)
        f.instantiate()
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
        f.exitInitializationMode()
        f.doStep(0.0, 1e-3)
        f.terminate()
        f.freeInstance()

    for _ in range(50):                                   # warm up: imports, caches
        cycle()
    before = memory()
    for _ in range(n):
        cycle()
    after = memory()
    slave = sys.modules[open(os.path.join(unzipped, "resources", "slavemodule.txt")).read().strip()]
    cls = [c for c in vars(slave).values() if isinstance(c, type) and c.__module__ == slave.__name__][0]
    made = [c for c in cls.__base__.__subclasses__() if c.__name__ == cls.__name__]
    print(json.dumps({"before": before, "after": after, "sys_path": len(sys.path),
                      "classes": len(made)}), flush=True)
    os._exit(0)          # pythonfmu's library can corrupt the heap at interpreter teardown
""")


@pytest.mark.parametrize("model", list(CONFIGS))
def test_instantiate_and_free_1000_times_without_memory_growth(built, tmp_path, model):
    """Measured (peak RSS before -> after 1000 cycles): about 2 kB per cycle remain, which
    pythonfmu 0.7.0's findClass keeps (the list of the slave class's MRO and the reprs of its
    classes, the resources path); before SlaveClass it was about 15 kB and a new class per cycle."""
    script = tmp_path / "cycles.py"
    script.write_text(CYCLES_SCRIPT)
    p = subprocess.run([sys.executable, str(script), str(built[model]), "1000"], capture_output=True,
                       text=True, timeout=600, cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    m = json.loads(p.stdout.strip().splitlines()[-1])
    growth = m["after"]["VmHWM"] - m["before"]["VmHWM"]
    print(f"{model}: peak RSS {m['before']['VmHWM']} kB before, {m['after']['VmHWM']} kB after "
          f"1000 instantiate/free cycles ({growth / 1000:.2f} kB per cycle), sys.path {m['sys_path']}")
    assert growth < 3 * 1000                             # kB: < 3 kB per cycle
    assert m["classes"] == 1                             # the slave class is made once (SlaveClass)
    assert m["sys_path"] < 20                            # pythonfmu's repeated resources entries are dropped
