"""The safety invariants of tests/unit/test_invariants.py on a smaller sample through the three
FMUs (a minimal Jacobi master in this process, tests/profiles.py).  The FMUs' results are not
compared with the core's here: the joystick FMU samples its profile at k h + h, not (k + 1) h,
and the paper's and robust laws switch on differences that small (the scenarios' co-simulation
is compared with the core in test_ssp.py and tests/system)."""
from __future__ import annotations

import numpy as np
import pytest
from fmpy import extract
from hypothesis import HealthCheck, given, settings

from ..profiles import run_fmus
from ..unit.test_invariants import SAGS, cases, check_invariants, draw

MODELS = ("WallMoPlant", "WallMoController", "WallMoJoystick")


@pytest.fixture(scope="module")
def unzipped(built, tmp_path_factory):
    return {m: extract(str(built[m]), str(tmp_path_factory.mktemp(m))) for m in MODELS}


def test_random_sessions_on_the_fmus_keep_the_limits(built, unzipped, tmp_path):
    clearance = np.full(3, np.inf)

    @settings(max_examples=12, deadline=None, derandomize=True, database=None,
              suppress_health_check=[HealthCheck.too_slow])
    @given(cases)
    def fmu_case(case):
        nonlocal clearance
        sc, strategy, label = draw(case)
        r = run_fmus(built, unzipped, sc, strategy, tmp_path)
        seen = check_invariants(r, label)          # None: a sag, recorded in SAGS
        if seen is not None:
            clearance = np.minimum(clearance, seen)

    sags = len(SAGS)
    fmu_case()
    print(f"FMUs: {len(SAGS) - sags} sagged into an end stop; the others' smallest clearance to a "
          f"joint limit {clearance.round(5).tolist()} (rad, m, rad)")
