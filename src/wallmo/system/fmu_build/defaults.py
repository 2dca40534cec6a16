"""An FMU's defaults, computed on the host: the default scenario's parameter start values and
its DefaultExperiment, written as JSON (DEFAULTS_FILE) into the FMU's resources.

The slaves read them at instantiation (wallmo_fmu_support.load_defaults), so that the plant and
the controller need not bundle the scenarios (and what they import: the joystick, the operator)
to know their defaults.  The start values are the default scenario's SSP parameter values of the
FMU's component (:func:`wallmo.system.ssp.format.scenario_values`), the values a run of it sets;
JSON's shortest float text reads back to the same double.
"""
from __future__ import annotations

import json

from ..ssp.format import COMPONENTS, scenario_values
from .loaders import variables


def fmu_defaults(model: str, core) -> dict:
    """``model``'s defaults from the bundled ``core``: {"scenario": name, "start": {parameter:
    value}, "experiment": {"start_time", "stop_time", "step_size"} [s]}, the experiment from 0 s
    to the default scenario's last whole step at its communication step.

    Raises ValueError if a start value is for no parameter of the FMU.
    """
    name = core.operation.scenarios.DEFAULT_SCENARIO
    sc = core.operation.scenarios.get(name)
    prefix = next(comp for comp, m in COMPONENTS.items() if m == model) + "."
    start = {key[len(prefix):]: value for key, value in scenario_values(name, core).items()
             if key.startswith(prefix)}
    parameters = {v.name for v in variables(model, core) if v.causality == "parameter"}
    unknown = sorted(set(start) - parameters)
    if unknown:
        raise ValueError(f"{model}: the default scenario {name!r} sets {', '.join(unknown)}, "
                         f"which {'is' if len(unknown) == 1 else 'are'} not a parameter of the FMU")
    return {"scenario": name, "start": start,
            "experiment": {"start_time": 0.0, "stop_time": round(sc.n_steps * sc.step, 12), "step_size": sc.step}}


def defaults_json(model: str, core) -> bytes:
    """fmu_defaults as DEFAULTS_FILE's bytes (keys sorted, so equal defaults give equal bytes)."""
    return (json.dumps(fmu_defaults(model, core), indent=1, sort_keys=True, allow_nan=False) + "\n").encode()
