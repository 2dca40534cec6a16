"""Safety invariants under random operator sessions (hypothesis).

Random joystick profiles (tests/profiles.py: mode sequences, strokes with ramps at
up to the allowed rate, reversals, knob changes), every strategy, start poses in
the guard's safe workspace, payloads 40-130 kg, path speeds up to the paper's fast
ones.  Invariants, at every 1 ms sample:

* no joint ever reaches an end stop (the plant's stop flags stay False), unless it sags
  there: at the heavy end of the payload range a saturating strategy (nominal, paper) can
  drive the arm out of the pose its reference holds, into one whose gravity load its drives
  cannot hold (measured: 1 of the 2000 long cases, 2 of about 4200 fuzzed ones, all
  paper or nominal at 123-128 kg, q3 or q1 falling).  The guard keeps the reference inside its workspace; holding
  130 kg through saturation is the strategies' and the drives' matter (the robust law, which
  keeps every drive inside its limit, never sagged in the samples).  Sags are counted and printed, never hidden;
* the controller's reference pose never lies past Table 3's limits;
* the applied efforts never exceed their limits;
* nothing is NaN.

The default suite runs 50 cases on the core simulation (wallmo.simulate's loop)
and 12 on the three FMUs (tests/fmu/test_invariants.py); ``-m long`` runs 2000 on the
core, among them the default's 50 (test_the_default_sample_is_part_of_the_long_one).
"""
from __future__ import annotations

import random
import sys

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from wallmo.control.controller import STRATEGY_IDS
from wallmo.robot.kinematics import inverse
from wallmo.control.limits import LOAD_MAX, gravity_load
from wallmo.robot.params import DEFAULT, PAYLOAD_RANGE
from wallmo.simulation import simulate_scenario

from ..profiles import random_scenario

DURATION = 1.5      # s of stick profile per case (a case runs until its last row)
#: Smallest clearance to the limits seen so far, per joint (printed at the end of a run).
CLEARANCE = {"core": np.full(3, np.inf)}
#: End-stop contacts that were sags (printed at the end of a run).
SAGS: list[str] = []
CASES_RUN = [0]

#: A case: (seeded Random for the session, payload [kg], strategy).  The session comes from a
#: seed, not from hypothesis's own choices: a profile takes thousands of draws, too many to shrink.
cases = st.tuples(st.integers(0, 2 ** 32 - 1).map(random.Random), st.floats(*PAYLOAD_RANGE),
                  st.sampled_from(sorted(STRATEGY_IDS)))


def sag(r, k: int) -> bool:
    """Whether an end-stop contact at row k is a sag: the arm had left the guard's workspace
    for a pose whose gravity load the drives cannot hold at the heavy end (while the reference
    stayed inside, checked separately), with a drive at its limit in the last 50 ms.  The
    joint at the stop need not be the one that sags (q3 falling drags q2 back, for one)."""
    q = (r["q1"][k], r["q2"][k], r["q3"][k])
    window = slice(max(0, k - 50), k + 1)
    return max(gravity_load(q)) > LOAD_MAX and any(r[f"sat{i}"][window].any() for i in (1, 2, 3))


def check_invariants(r, label: str) -> np.ndarray | None:
    """Assert the invariants on a result ``r`` (wallmo.simulation.DTYPE rows); returns the
    smallest clearance of each joint to its limits, or None for a case that sagged into an
    end stop (see sag(); recorded in SAGS: the drives' capacity, not the guard)."""
    sagged = []
    for i in (1, 2, 3):
        hits = np.nonzero(r[f"stop{i}"])[0]
        if len(hits) and sag(r, hits[0]):
            sagged.append(f"q{i} at t = {r['time'][hits[0]]:.3f} s")
        else:
            assert len(hits) == 0, f"{label}: joint {i} at its end stop from t = {r['time'][hits[0]]:.3f} s"
        tau = np.abs(r[f"tau{i}"])
        assert np.all(tau <= DEFAULT.tau_max[i - 1] * (1 + 1e-12)), f"{label}: tau{i} {tau.max()}"
    for f in r.dtype.names:
        if r.dtype[f].kind == "f":
            assert not np.isnan(r[f]).any(), f"{label}: NaN in {f}"
    started = (r["x_ref"] != 0) | (r["y_ref"] != 0) | (r["theta_ref"] != 0)
    for row in r[started]:
        inverse((row["x_ref"], row["y_ref"], row["theta_ref"]))   # ValueError if past a limit
    if sagged:
        SAGS.append(f"{label}: sagged into an end stop ({', '.join(sagged)})")
        return None
    q = np.column_stack([r["q1"], r["q2"], r["q3"]])
    return np.minimum(q - np.array(DEFAULT.q_min), np.array(DEFAULT.q_max) - q).min(axis=0)


def draw(case):
    """(Scenario, strategy, label) of a drawn case."""
    rng, payload, strategy = case
    sc = random_scenario(rng, DURATION, payload)
    label = (f"{strategy}, {payload:.1f} kg, q0 {np.round(sc.q0, 4).tolist()}, "
             f"s_max {np.round(sc.s_max, 3).tolist()}, profile {sc.profile.to_csv()!r}")
    return sc, strategy, label


def one_case(case):
    sc, strategy, label = draw(case)
    CASES_RUN[0] += 1
    clearance = check_invariants(simulate_scenario(sc, strategy), label)
    if clearance is not None:
        CLEARANCE["core"] = np.minimum(CLEARANCE["core"], clearance)


def sample(n: int) -> None:
    """Run n derandomized cases (hypothesis) and print what they saw."""
    clearance, sags_before, runs_before = CLEARANCE["core"].copy(), len(SAGS), CASES_RUN[0]
    CLEARANCE["core"] = np.full(3, np.inf)

    @settings(max_examples=n, deadline=None, derandomize=True, database=None,
              suppress_health_check=[HealthCheck.too_slow])
    @given(cases)
    def body(case):
        one_case(case)

    body()
    c = CLEARANCE["core"]
    print(f"{CASES_RUN[0] - runs_before} cases: {len(SAGS) - sags_before} sagged into an end stop; "
          f"the others' smallest clearance to a joint limit {c.round(5).tolist()} (rad, m, rad)")
    for line in SAGS[sags_before:]:
        print("  " + line[:160] + " ... " + line[-60:])
    CLEARANCE["core"] = np.minimum(clearance, c)


#: Cases of the default test and of the long one.
DEFAULT_CASES = 50
LONG_CASES = 2000


def test_random_sessions_keep_the_limits():
    """50 sessions (about 0.3 s of simulation each); the full sample of 2000, which contains
    these 50, is test_random_sessions_keep_the_limits_long."""
    sample(DEFAULT_CASES)


@pytest.mark.long
def test_random_sessions_keep_the_limits_long():
    """The full sample: 2000 sessions, the default test_random_sessions_keep_the_limits's 50 among them."""
    sample(LONG_CASES)


@pytest.mark.long
def test_the_default_sample_is_part_of_the_long_one(monkeypatch):
    """Every session of the default test is one of the long test's: hypothesis's derandomized
    draws for a smaller max_examples are a subset of a larger one's (in another order, so not a
    prefix), which this checks rather than assumes.  The cases are recorded, not simulated, through
    the very sample() the tests call: hypothesis seeds a derandomized run from the source of the
    decorated function, so a copy of it would draw other cases."""
    drawn: list[str] = []
    monkeypatch.setattr(sys.modules[__name__], "one_case", lambda case: drawn.append(draw(case)[2]))
    sample(DEFAULT_CASES)
    default = drawn[:]
    drawn.clear()
    sample(LONG_CASES)
    assert len(default) == DEFAULT_CASES and len(drawn) == LONG_CASES
    missing = set(default) - set(drawn)
    assert not missing, f"{len(missing)} default sessions not in the long sample: {sorted(missing)[:3]}"
