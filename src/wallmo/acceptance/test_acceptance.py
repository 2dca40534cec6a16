"""The acceptance cases (wallmo.acceptance.cases) as pytest tests: one test per case.

    pytest --pyargs wallmo.acceptance [--wallmo-fmu COMPONENT=FILE ...] [-k EXPR] [--junitxml FILE]
"""
from __future__ import annotations

import pytest

from wallmo import api
from wallmo.acceptance.cases import CASES, ProbeCase, run_failures


def test_interface(bench):
    """Each candidate FMU fits its component's interface (every connector the SSD wires, every
    parameter the scenarios set)."""
    problems = []
    for comp, fmu in bench.fmus.items():
        for scenario in ("install", "lift", "slide", "move"):
            problems += [p for p in api.check_fmu(comp, fmu, ssp=bench.ssp, scenario=scenario,
                                                  strategy=bench.strategy, payload=90.0) if p not in problems]
    bench.record("interface", problems)
    assert not problems, "; ".join(problems)


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_case(bench, case):
    if isinstance(case, ProbeCase):
        failures = bench.probe(case.probe, case.component)
        bench.record(case.id, failures)
        assert not failures, "; ".join(failures)
        return
    result = None
    params = case.run_params(bench.bounds)
    try:
        result = api.run(case.scenario, bench.strategy, bench.master, ssp=bench.ssp, fmus=bench.fmus, **params)
        failures = run_failures(case, result)
    except api.RunFailed as e:
        result = e.result
        failures = [f"the run failed: {e}"]
    except api.RunError as e:
        failures = [f"cannot run: {e}"]
    bench.record(case.id, failures, result)
    assert not failures, "; ".join(failures)
