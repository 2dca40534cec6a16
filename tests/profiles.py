"""Random operator sessions for the property tests and the long run (test helper, not product).

:func:`random_profile` draws a joystick profile that honours every rule of
:mod:`wallmo.operation.joystick` by construction: strokes of the stick (ramps no faster
than ALPHA_RATE_MAX, reversals, holds, full deflections), knob changes, pauses,
and mode changes only while the stick rests.  :func:`random_start` draws a start
pose in the guard's safe workspace (:func:`wallmo.control.limits.inside`): at least
MARGIN from every joint limit and holdable with headroom at any payload.
Both take a ``random.Random`` (hypothesis: ``st.randoms()``).
"""
from __future__ import annotations

import random

from wallmo.operation.joystick import ALPHA_RATE_MAX, Profile
from wallmo.control.limits import inside
from wallmo.robot.params import DEFAULT
from wallmo.operation.scenarios import Scenario

#: The paper's fast path speeds (Move m/s, Slide rad/s, Lift m/s): scenarios move, slide, lift.
FAST_S_MAX = (1.5, 3.0, 3.0)


def _ramp(rng: random.Random, da: float, slowest: float = 0.4) -> float:
    """Duration of a stick change by da: at most as fast as the rule allows, often at the limit."""
    fastest = max(abs(da) / ALPHA_RATE_MAX, 1e-3)       # rows at least 1 ms apart
    return fastest if rng.random() < 0.3 else max(fastest, rng.uniform(0.0, slowest))


def random_profile(rng: random.Random, duration: float, source: str = "<random session>") -> Profile:
    """A valid joystick profile of about ``duration`` seconds (rows: time, mode, alpha, knob)."""
    mode = rng.randrange(4)
    rows = [(0.0, mode, 0.0, rng.random())]
    t = 0.0
    while t < duration:
        alpha = 0.0
        for _ in range(1 + rng.randrange(3)):           # a stroke: one to three stick targets
            target = rng.choice((-1.0, 1.0)) if rng.random() < 0.3 else rng.uniform(-1.0, 1.0)
            t += _ramp(rng, target - alpha)
            alpha = target
            rows.append((t, mode, alpha, 0.0 if rng.random() < 0.05 else rng.random()))
            if rng.random() < 0.7:                      # hold the deflection a while
                t += rng.uniform(1e-3, 1.0)
                rows.append((t, mode, alpha, rows[-1][3]))
        t += _ramp(rng, alpha)                          # release the stick
        rows.append((t, mode, 0.0, rng.random()))
        if rng.random() < 0.7:                          # a pause, maybe another mode
            t += rng.uniform(0.001, 0.4)
            mode = rng.randrange(4) if rng.random() < 0.8 else mode
            rows.append((t, mode, 0.0, rng.random()))
    return Profile.from_rows(rows, source=source)


def random_start(rng: random.Random, p=DEFAULT) -> tuple[float, float, float]:
    """A start pose in the safe workspace (rejection sampling over Table 3's ranges)."""
    while True:
        q = tuple(rng.uniform(p.q_min[i], p.q_max[i]) for i in range(3))
        if inside(q, p):
            return q


def random_scenario(rng: random.Random, duration: float, payload: float,
                    speed_scale: float = 1.0) -> Scenario:
    """A random session: start pose, path speeds up to speed_scale x FAST_S_MAX, profile."""
    q0 = random_start(rng)
    s_max = tuple(rng.uniform(0.01, speed_scale * top) for top in FAST_S_MAX)
    prof = random_profile(rng, duration)
    return Scenario("random", q0, prof, s_max, float(payload), stop_time=round(prof.end_time, 3))


class FmuSystem:
    """The three FMUs under a minimal Jacobi master in this process, as the SSP couples them
    (every input 0.0 before the first exchange, as under fmpy), stepped at t = k h.

    ``plant``/``controller`` parameters by name; the joystick plays ``profile`` (a CSV path).
    :meth:`step` advances one period and returns every output, by name.
    """

    #: (component, output) -> (component, input) of the SSP's connections.
    WIRES = ([("controller", f"qd_ref{i}", "plant", f"qd_ref{i}") for i in (1, 2, 3)]
             + [("plant", f"{v}{i}", "controller", f"{v}{i}") for v in ("q", "qd", "tau", "sat") for i in (1, 2, 3)]
             + [("joystick", v, "controller", v) for v in ("mode", "alpha", "knob")])
    TYPES = ("Real", "Integer", "Boolean")

    def __init__(self, built, unzipped, plant: dict, controller: dict, profile: str, name: str = "s"):
        from fmpy import read_model_description
        from fmpy.fmi2 import FMU2Slave

        self.fmus, self.vars = {}, {}
        for comp, model, params in (("plant", "WallMoPlant", plant), ("controller", "WallMoController", controller),
                                    ("joystick", "WallMoJoystick", {"scenario": 0})):
            md = read_model_description(str(built[model]))
            fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped[model], instanceName=f"{name}_{comp}",
                            modelIdentifier=md.coSimulation.modelIdentifier)
            fmu.instantiate()
            fmu.setupExperiment(startTime=0.0)
            self.fmus[comp], self.vars[comp] = fmu, {v.name: v for v in md.modelVariables}
            for key, value in params.items():
                self._set(comp, {key: value})
            if comp == "joystick":
                fmu.setString([self.vars[comp]["profile_file"].valueReference], [str(profile)])
            fmu.enterInitializationMode()
            fmu.exitInitializationMode()
        # outputs read after every step, per component and type: (names, value references)
        self.reads = {comp: {t: ([v.name for v in vs.values() if v.causality == "output" and v.type == t],)
                             for t in self.TYPES} for comp, vs in self.vars.items()}
        for comp, by_type in self.reads.items():
            for t, (names,) in by_type.items():
                by_type[t] = (names, [self.vars[comp][n].valueReference for n in names])
        self.writes = {}
        for src, out, dst, inp in self.WIRES:
            v = self.vars[dst][inp]
            self.writes.setdefault(dst, {}).setdefault(v.type, []).append((v.valueReference, out))
        self.k = 0
        self.last = {n: 0 for _, n, _, _ in self.WIRES}            # every input 0.0 at first

    def _set(self, comp, values: dict):
        fmu, vars_ = self.fmus[comp], self.vars[comp]
        for name, value in values.items():
            v = vars_[name]
            {"Real": fmu.setReal, "Integer": fmu.setInteger, "Boolean": fmu.setBoolean}[v.type](
                [v.valueReference], [int(value) if v.type == "Integer" else bool(value) if v.type == "Boolean"
                                     else float(value)])

    def step(self, h: float) -> dict:
        """One communication step [k h, (k + 1) h]; returns every output at (k + 1) h."""
        for comp, by_type in self.writes.items():
            fmu = self.fmus[comp]
            for t, pairs in by_type.items():
                vrs = [vr for vr, _ in pairs]
                vals = [self.last[n] for _, n in pairs]
                if t == "Real":
                    fmu.setReal(vrs, [float(x) for x in vals])
                elif t == "Integer":
                    fmu.setInteger(vrs, [int(x) for x in vals])
                else:
                    fmu.setBoolean(vrs, [bool(x) for x in vals])
        t = self.k * h
        for comp in ("plant", "controller", "joystick"):
            self.fmus[comp].doStep(t, h)
        self.k += 1
        out = {}
        for comp, by_type in self.reads.items():
            fmu = self.fmus[comp]
            for typ, (names, vrs) in by_type.items():
                if names:
                    get = {"Real": fmu.getReal, "Integer": fmu.getInteger, "Boolean": fmu.getBoolean}[typ]
                    out.update(zip(names, get(vrs)))
        self.last = out
        return out

    def free(self):
        for fmu in self.fmus.values():
            fmu.terminate()
            fmu.freeInstance()


def run_fmus(built, unzipped, sc: Scenario, strategy: str, tmp):
    """Scenario ``sc`` on the three FMUs (see FmuSystem); rows at t = k h from k = 1, fields as
    wallmo.simulation.DTYPE."""
    import numpy as np

    from wallmo.control.controller import STRATEGY_IDS
    from wallmo.simulation import DTYPE

    csv = tmp / "profile.csv"
    sc.profile.to_csv(csv)
    system = FmuSystem(built, unzipped,
                       {"q1_0": sc.q0[0], "q2_0": sc.q0[1], "q3_0": sc.q0[2], "payload": sc.payload,
                        "h_int": sc.h_int},
                       {"strategy": STRATEGY_IDS[strategy], "s_max_move": sc.s_max[0],
                        "s_max_slide": sc.s_max[1], "s_max_lift": sc.s_max[2]}, csv)
    n = int(round(sc.stop_time / sc.step))
    out = np.zeros(n, DTYPE)
    try:
        for k in range(n):
            row = system.step(sc.step)
            out[k]["time"] = (k + 1) * sc.step
            for f in DTYPE.names[1:]:
                out[k][f] = row[f]
    finally:
        system.free()
    return out
