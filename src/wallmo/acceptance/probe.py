"""Checks of one FMU on its own, run in a separate process so that a crash is a result, not the end.

    python -m wallmo.acceptance.probe startup-hold controller CONTROLLER.fmu
    python -m wallmo.acceptance.probe bad-inputs COMPONENT FMU

prints one JSON object: ``failures`` (one line each) and ``checked`` (how many calls were
checked).  Status codes are FMI 2.0's (0 OK, 1 Warning, 2 Discard, 3 Error, 4 Fatal).
"""
from __future__ import annotations

import json
import math
import os
import sys
import tempfile
from dataclasses import dataclass
from typing import Any

from ..operation.scenarios import LIFT_Q0
from .cases import INVALID_STATES

STATUS = {0: "fmi2OK", 1: "fmi2Warning", 2: "fmi2Discard", 3: "fmi2Error", 4: "fmi2Fatal"}
ERROR = 3
H = 1e-3
#: Plant measurements of a valid state (the Lift start pose at rest), and the stick.
VALID = {"q1": LIFT_Q0[0], "q2": LIFT_Q0[1], "q3": LIFT_Q0[2], "mode": 3, "alpha": 0.5, "knob": 1.0}


class Instance:
    """One instance of an FMU under fmpy, its variables by name."""

    def __init__(self, path: str, unzipped: str, md, name: str):
        from fmpy.fmi2 import FMU2Slave

        self.md = md
        self.vars = {v.name: v for v in md.modelVariables}
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped,
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate(loggingOn=False)
        self.fmu.setupExperiment(startTime=0.0)

    def set(self, **values: Any) -> None:
        for name, value in values.items():
            v = self.vars.get(name)
            if v is None:
                continue
            setter = {"Real": self.fmu.setReal, "Integer": self.fmu.setInteger,
                      "Boolean": self.fmu.setBoolean}[v.type]
            setter([v.valueReference], [{"Real": float, "Integer": int, "Boolean": bool}[v.type](value)])

    def set_inputs(self, **values: Any) -> None:
        """Set those of ``values`` that are inputs of this FMU (FMI forbids setting an output)."""
        self.set(**{k: x for k, x in values.items() if k in self.vars and self.vars[k].causality == "input"})

    def real(self, name: str) -> float:
        return self.fmu.getReal([self.vars[name].valueReference])[0]

    def initialise(self) -> None:
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()


def _status(call) -> int:
    """The FMI status of ``call()`` (0 if it returned normally)."""
    from fmpy.fmi1 import FMICallException

    try:
        call()
    except FMICallException as e:
        return int(e.status)
    return 0


def _joints(q) -> str:
    return "(" + ", ".join(f"{v:.4g}" for v in q) + ")"


def startup_hold(path: str, unzipped: str, md, component: str = "controller") -> dict[str, Any]:
    """The controller commands qd_ref = 0 on every step whose measurements are no valid state."""
    failures, checked = [], 0
    refs = [f"qd_ref{i}" for i in (1, 2, 3)]
    missing = [r for r in refs if r not in {v.name for v in md.modelVariables}]
    if missing:             # an interface problem, as `wallmo check` reports it
        return {"failures": [f"connector controller.{r}: no such output" for r in missing], "checked": 0}
    for k, (q, qd) in enumerate(INVALID_STATES):
        f = Instance(path, unzipped, md, f"hold{k}")
        f.set(s_max_lift=3.0)
        f.initialise()
        f.set(mode=3, alpha=1.0, knob=1.0, **{f"q{i + 1}": q[i] for i in range(3)},
              **{f"qd{i + 1}": qd[i] for i in range(3)})
        for step in range(3):
            status = _status(lambda: f.fmu.doStep(step * H, H))
            checked += 1
            if status >= ERROR:
                failures.append(f"q = {_joints(q)}: step {step + 1} returned {STATUS[status]}")
                break
            got = [f.real(r) for r in refs]
            if any(v != 0.0 for v in got):
                failures.append(f"q = {_joints(q)} (no valid state): step {step + 1} commands qd_ref = "
                                f"({', '.join(f'{v:.3g}' for v in got)}), not 0")
                break
    return {"failures": failures, "checked": checked}


@dataclass(frozen=True)
class StaysAtRest:
    """An output that moves the arm coped safely when it is 0 (a speed command, the stick), or
    what the same step with valid inputs gives (the bad input was not used)."""

    names: tuple[str, ...]

    def safe(self, before: dict[str, float], after: dict[str, float], valid: dict[str, float]) -> bool:
        return (all(after[n] == 0.0 for n in self.names) or all(after[n] == valid[n] for n in self.names))


@dataclass(frozen=True)
class StaysPut:
    """An output that is the arm's position coped safely when it did not change over the step, or
    is what the same step with valid inputs gives (the bad input was not used)."""

    names: tuple[str, ...]

    def safe(self, before: dict[str, float], after: dict[str, float], valid: dict[str, float]) -> bool:
        return (all(after[n] == before[n] for n in self.names) or all(after[n] == valid[n] for n in self.names))


#: What "does not move the arm" is for each component's outputs.
ARM = {"plant": StaysPut(("q1", "q2", "q3")), "controller": StaysAtRest(("qd_ref1", "qd_ref2", "qd_ref3")),
       "joystick": StaysAtRest(("alpha",))}
#: FMI statuses by which an FMU refuses a call: it hands nothing on.
REFUSED = (2, 3, 4)


def bad_inputs(path: str, unzipped: str, md, component: str) -> dict[str, Any]:
    """Each non-finite Real input (NaN, inf) is refused (fmi2Discard, fmi2Error or fmi2Fatal,
    when set or on the step after) or coped with (fmi2OK or fmi2Warning, every Real output
    finite, and the arm not moved: :data:`ARM`); without Real inputs, each out-of-range
    parameter is refused at initialisation."""
    failures, checked = [], 0
    inputs = [v for v in md.modelVariables if v.causality == "input" and v.type == "Real"]
    outputs = [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    arm = ARM[component]
    for v in inputs:
        for bad in (math.nan, math.inf):
            f, twin = (Instance(path, unzipped, md, f"{k}_{v.name}") for k in ("bad", "valid"))
            for g in (f, twin):
                g.initialise()
                g.set_inputs(**VALID)
                first = _status(lambda: g.fmu.doStep(0.0, H))
                if first in REFUSED:
                    failures.append(f"a step with valid inputs returned {STATUS[first]}")
                    return {"failures": failures, "checked": checked + 1}
            before = {n: f.real(n) for n in outputs}
            status = _status(lambda: f.set(**{v.name: bad}))
            if status not in REFUSED:
                status = _status(lambda: f.fmu.doStep(H, H))
            checked += 1
            if status in REFUSED:
                continue
            twin.fmu.doStep(H, H)
            after = {n: f.real(n) for n in outputs}
            valid = {n: twin.real(n) for n in outputs}
            handed_on = [n for n in outputs if not math.isfinite(after[n])]
            if handed_on:
                failures.append(f"input {v.name} = {bad}: {STATUS[status]} and it hands on "
                                f"{', '.join(f'{n} = {after[n]}' for n in handed_on)}")
            elif not arm.safe(before, after, valid):
                failures.append(f"input {v.name} = {bad}: {STATUS[status]} and it moves the arm ("
                                + ", ".join(f"{n} = {after[n]:.3g}" for n in arm.names) + ")")
    if inputs:
        return {"failures": failures, "checked": checked}
    for v in md.modelVariables:
        if v.causality != "parameter" or v.type not in ("Real", "Integer") or v.max is None:
            continue
        bad = float(v.max) + 1 if v.type == "Real" else int(v.max) + 1
        f = Instance(path, unzipped, md, f"bad_{v.name}")
        status = max(_status(lambda: f.set(**{v.name: bad})), _status(f.initialise))
        checked += 1
        if status not in REFUSED:
            failures.append(f"parameter {v.name} = {bad} (above its max {v.max}): initialisation "
                            f"returned {STATUS[status]}, not a refusal (fmi2Discard, fmi2Error or fmi2Fatal)")
    return {"failures": failures, "checked": checked}


PROBES = {"startup-hold": startup_hold, "bad-inputs": bad_inputs}


def main(argv: list[str]) -> int:
    from fmpy import extract, read_model_description

    probe, component, path = argv
    md = read_model_description(path, validate=False)
    with tempfile.TemporaryDirectory(prefix="wallmo_probe_") as tmp:
        report = PROBES[probe](path, extract(path, tmp), md, component)
    print(json.dumps(report))
    return 0


if __name__ == "__main__":
    status = main(sys.argv[1:])
    sys.stdout.flush()
    os._exit(status)        # no interpreter teardown after pythonfmu ran in-process (see wallmo.console.script)
