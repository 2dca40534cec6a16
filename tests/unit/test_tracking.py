"""Tracking at full stick speed from random start poses (a fixed seed), with the exchange delay
compensated (wallmo.control.prediction).

A case: a start pose anywhere in the guard's safe workspace (tests/profiles.random_start), a
payload of 40-130 kg, one primitive at the paper's fast path speed (Move 1.5 m/s, Slide 3 rad/s,
Lift 3 m/s) in either direction, the stick ramped to full deflection and held, or released
again; 0.4 s on the core simulation at 1 ms (which agrees with the SSP run to 1e-9,
tests/system/test_saturation.py).  Every case runs the nominal and the robust strategy.

* Unsaturated tracking (no drive at its limit at any sample), nominal and robust: the max path
  error is at most 0.1 mm.
* robust, saturating cases included: at most 0.5 mm, no end stop, at most 5 leader switches in
  any second.

Targets that the measurements miss are strict xfails that say by how much (the reasons below).

The default suite runs the first 40 cases and the hardest of the first 2000 (DEFAULT_CASES), ``-m long``
the first 2000, which contain them.  The before/after table against the
communication step is in docs/results.md (``wallmo study``).
"""
from __future__ import annotations

import functools
import math
import random

import numpy as np
import pytest

from wallmo import analysis
from wallmo.operation import scenarios
from wallmo.robot.params import PAYLOAD_RANGE
from wallmo.simulation import simulate_scenario

from ..profiles import FAST_S_MAX, random_start

#: Targets [mm] and leader switches in any one second.
UNSATURATED_MM = 0.1
ROBUST_MM = 0.5
SWITCHES_PER_S = 5
DURATION = 0.4       # s per case
PRIMITIVES = ("move", "slide", "lift")

#: Seed of the cases: the same cases on every run and in every process (hypothesis's derandomized
#: draws were seen to differ between a run of this module alone and one after other modules).
SEED = 2017


def draw_cases(n: int, seed: int = SEED):
    """n cases: (seed of the start pose's Random, payload [kg], primitive, direction, released,
    ramp [s], hold [s]).  The stick ramps no faster than the joystick's rule (50 /s)."""
    rng = random.Random(seed)
    for _ in range(n):
        yield (rng.getrandbits(32), rng.uniform(*PAYLOAD_RANGE), rng.choice(PRIMITIVES),
               rng.choice((1.0, -1.0)), rng.random() < 0.5, rng.uniform(0.02, 0.2), rng.uniform(0.001, 0.2))


#: The long tests' cases, drawn once (cheap: a few random numbers each).
LONG_N = 2000
CASES = tuple(draw_cases(LONG_N))
#: The default tests' cases: the first 40, and those of the first 2000 that came nearest a target
#: (measured): the robust strategy's largest errors (33: 0.3836 mm, 197: 0.2827 mm, 809: 0.4040 mm)
#: and most leader switches (97, 108: 4 in a second), the largest unsaturated errors that meet the
#: target (robust: 124, 386, 889, 0.0685-0.0780 mm; nominal: 138, 175, 1748, 0.0624-0.0883 mm) and
#: the robust cases that once missed it (687, 1294).  Nominal's case 1423, the one miss (0.1244 mm),
#: is the long xfail's.
DEFAULT_CASES = tuple(range(40)) + (97, 108, 124, 138, 175, 197, 386, 687, 809, 889, 1294, 1748)
LONG_CASES = tuple(range(LONG_N))
#: What the default tests ran before the hard cases were picked, kept as a long test's sample.
FIRST_200 = tuple(range(200))


def scenario(case) -> tuple[scenarios.Scenario, str]:
    seed, payload, prim, alpha, released, ramp, hold = case
    mode = PRIMITIVES.index(prim) + 1
    q0 = random_start(random.Random(seed))
    sc = scenarios.get(prim, q0=q0, payload=payload, s_max=FAST_S_MAX[mode - 1], ramp=ramp,
                       alpha=alpha, hold=hold if released else None, stop_time=DURATION)
    label = (f"{prim} {'+' if alpha > 0 else '-'} {'released' if released else 'held'}, "
             f"{payload:.1f} kg, q0 {np.round(q0, 4).tolist()}, ramp {ramp:.3f} s"
             + (f", hold {hold:.3f} s" if released else ""))
    return sc, label


def figures(r) -> dict:
    s = analysis.summary(r)
    return {"error_mm": s["max_path_error_mm"], "saturated": any(r[f"sat{i}"].any() for i in (1, 2, 3)),
            "end_stop": any(s[f"end_stop_{i}_s"] > 0 for i in (1, 2, 3)),
            "switches_per_s": s["max_switches_per_s"]}


@functools.lru_cache(maxsize=None)
def case_figures(k: int) -> dict:
    """{strategy: figures} of case k of CASES (cached: the default tests' cases are among the long
    tests', and each case is simulated once per process)."""
    sc, _ = scenario(CASES[k])
    return {strategy: figures(simulate_scenario(sc, strategy)) for strategy in ("nominal", "robust")}


@functools.lru_cache(maxsize=None)
def sample(ks: tuple[int, ...]) -> tuple[dict, list[str], list[str], list[str]]:
    """Run the cases ks of CASES; ({strategy: [figures]}, the robust cases above the switch target,
    the unsaturated cases above UNSATURATED_MM, the robust cases above ROBUST_MM or at an end stop).

    Every target is counted over all cases (each failing case printed with what reproduces it)
    and checked by its own test, so that one run of the cases serves them all.
    """
    seen: dict[str, list] = {"nominal": [], "robust": []}
    switching: list[str] = []
    off_path: list[str] = []
    robust_off: list[str] = []

    def body(k, case):
        _, label = scenario(case)
        label = f"case {k}: {label}"
        for strategy in seen:
            f = case_figures(k)[strategy]
            seen[strategy].append(f)
            if not f["saturated"] and f["error_mm"] > UNSATURATED_MM:
                off_path.append(f"{strategy}, {label}: {f['error_mm']:.4f} mm")
            if strategy == "robust":
                if f["error_mm"] > ROBUST_MM or f["end_stop"]:
                    robust_off.append(f"{label}: {f['error_mm']:.4f} mm, end stop {f['end_stop']}")
                if f["switches_per_s"] > SWITCHES_PER_S:
                    switching.append(f"{label}: {f['switches_per_s']} switches in a second")

    for k in ks:
        body(k, CASES[k])
    for strategy, rows in seen.items():
        free = [f["error_mm"] for f in rows if not f["saturated"]]
        print(f"{strategy}: {len(rows)} cases, {len(free)} unsaturated (max path error "
              f"{max(free, default=math.nan):.4f} mm); all: max {max(f['error_mm'] for f in rows):.4f} mm, "
              f"{sum(f['end_stop'] for f in rows)} end stops, "
              f"max {max(f['switches_per_s'] for f in rows)} leader switches in a second")
    for line in switching:
        print("  robust above the switch target: " + line)
    for line in off_path:
        print("  unsaturated above the path-error target: " + line)
    for line in robust_off:
        print("  robust above 0.5 mm or at an end stop: " + line)
    return seen, switching, off_path, robust_off


def check_robust(ks: tuple[int, ...]) -> None:
    robust_off = sample(ks)[3]
    assert not robust_off, robust_off


def check_tracking(ks: tuple[int, ...]) -> None:
    seen, _, off_path, _ = sample(ks)
    for strategy, rows in seen.items():
        # the unsaturated bound must have been tested, not only stated
        free = [f for f in rows if not f["saturated"]]
        assert len(free) >= len(ks) // 40, f"{strategy}: only {len(free)} unsaturated cases of {len(rows)}"
    assert not off_path, off_path


def test_random_poses_track_at_full_stick_speed():
    """DEFAULT_CASES; the first 200 are test_random_poses_track_at_full_stick_speed_first_200's,
    the first 2000 test_random_poses_track_at_full_stick_speed_long's."""
    check_tracking(DEFAULT_CASES)


def test_random_poses_robust_within_0_5_mm_and_no_end_stop():
    """DEFAULT_CASES; the first 2000 are test_random_poses_robust_within_0_5_mm_and_no_end_stop_long's."""
    check_robust(DEFAULT_CASES)


def test_random_poses_robust_switches_at_most_5_per_s():
    """DEFAULT_CASES; the first 2000 are test_random_poses_robust_switches_at_most_5_per_s_long's."""
    assert not sample(DEFAULT_CASES)[1]


UNSATURATED_LONG_REASON = (
    "measured over the 2000 cases: 1 unsaturated case above 0.1 mm, nominal's (0.1244 mm, case 1423: "
    "Lift - held at 85.7 kg); robust's unsaturated cases are within 0.0780 mm (176 of 2000, case 889: "
    "Slide + held at 41.1 kg) since its planner takes the arm model's bound at the identified payload "
    "interval (0.4519 mm in case 687, a Slide + held at 41.0 kg, and 0.1710 mm in case 1294 before)")


@pytest.mark.long
def test_random_poses_robust_within_0_5_mm_and_no_end_stop_long():
    """Measured: 0.4040 mm worst (case 809, Slide - held at 101.9 kg; case 33, Slide - held at 54.9 kg,
    which saturates joints 1 and 3 throughout, 0.3836 mm; 0.4501 mm before the first sample at rest
    identified, rho was 0.995 and the guards' shares followed the model's error, 0.300 mm before the
    arm model's bound), no end stop.  The default test_random_poses_robust_within_0_5_mm_and_no_end_stop
    runs DEFAULT_CASES of these."""
    check_robust(LONG_CASES)


@pytest.mark.long
@pytest.mark.xfail(strict=True, reason=UNSATURATED_LONG_REASON)
def test_random_poses_track_at_full_stick_speed_long():
    """The first 2000 cases; the default test_random_poses_track_at_full_stick_speed runs DEFAULT_CASES."""
    check_tracking(LONG_CASES)


@pytest.mark.long
def test_random_poses_track_at_full_stick_speed_first_200():
    """The first 200 cases, where every unsaturated case meets the target (nominal within 0.0749 mm,
    case 138; robust within 0.0685 mm, case 124): the xfail over 2000 above would not notice a
    new miss among them.  The default test_random_poses_track_at_full_stick_speed runs DEFAULT_CASES."""
    check_tracking(FIRST_200)


@pytest.mark.long
def test_random_poses_robust_switches_at_most_5_per_s_long():
    """The first 2000 cases (at most 4 switches in a second, first in case 97); the default
    test_random_poses_robust_switches_at_most_5_per_s runs DEFAULT_CASES."""
    assert not sample(LONG_CASES)[1]
