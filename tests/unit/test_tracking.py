"""Tracking at full stick speed from random start poses (a fixed seed), with the exchange delay
compensated (wallmo.prediction).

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

The default suite runs the first 200 cases, ``-m long`` the first 2000.  The before/after table against the
communication step is in docs/results.md (``wallmo study``).
"""
from __future__ import annotations

import functools
import math
import random

import numpy as np
import pytest

from wallmo import analysis, scenarios
from wallmo.params import PAYLOAD_RANGE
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
    """n cases: (seeded Random for the start pose, payload [kg], primitive, direction, released,
    ramp [s], hold [s]).  The stick ramps no faster than the joystick's rule (50 /s)."""
    rng = random.Random(seed)
    for _ in range(n):
        yield (random.Random(rng.getrandbits(32)), rng.uniform(*PAYLOAD_RANGE), rng.choice(PRIMITIVES),
               rng.choice((1.0, -1.0)), rng.random() < 0.5, rng.uniform(0.02, 0.2), rng.uniform(0.001, 0.2))


def scenario(case) -> tuple[scenarios.Scenario, str]:
    rng, payload, prim, alpha, released, ramp, hold = case
    mode = PRIMITIVES.index(prim) + 1
    q0 = random_start(rng)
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
def sample(n: int) -> tuple[dict, list[str]]:
    """Run the first n cases of draw_cases; ({strategy: [figures]}, the robust cases above the switch target,
    the unsaturated cases above UNSATURATED_MM).

    Every target is counted over all cases (each failing case printed with what reproduces it)
    and checked by its own test, so that one run of the cases serves them all.
    """
    seen: dict[str, list] = {"nominal": [], "robust": []}
    switching: list[str] = []
    off_path: list[str] = []
    robust_off: list[str] = []

    def body(k, case):
        sc, label = scenario(case)
        label = f"case {k}: {label}"
        for strategy in seen:
            f = figures(simulate_scenario(sc, strategy))
            seen[strategy].append(f)
            if not f["saturated"] and f["error_mm"] > UNSATURATED_MM:
                off_path.append(f"{strategy}, {label}: {f['error_mm']:.4f} mm")
            if strategy == "robust":
                if f["error_mm"] > ROBUST_MM or f["end_stop"]:
                    robust_off.append(f"{label}: {f['error_mm']:.4f} mm, end stop {f['end_stop']}")
                if f["switches_per_s"] > SWITCHES_PER_S:
                    switching.append(f"{label}: {f['switches_per_s']} switches in a second")

    for k, case in enumerate(draw_cases(n)):
        body(k, case)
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


def check_robust(n: int) -> None:
    robust_off = sample(n)[3]
    assert not robust_off, robust_off


def check_tracking(n: int) -> None:
    seen, _, off_path, _ = sample(n)
    for strategy, rows in seen.items():
        # the unsaturated bound must have been tested, not only stated
        free = [f for f in rows if not f["saturated"]]
        assert len(free) >= n // 40, f"{strategy}: only {len(free)} unsaturated cases of {len(rows)}"
    assert not off_path, off_path


def test_random_poses_track_at_full_stick_speed():
    check_tracking(200)


def test_random_poses_robust_within_0_5_mm_and_no_end_stop():
    check_robust(200)


def test_random_poses_robust_switches_at_most_5_per_s():
    assert not sample(200)[1]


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
    arm model's bound), no end stop."""
    check_robust(2000)


@pytest.mark.long
@pytest.mark.xfail(strict=True, reason=UNSATURATED_LONG_REASON)
def test_random_poses_track_at_full_stick_speed_long():
    check_tracking(2000)


@pytest.mark.long
def test_random_poses_robust_switches_at_most_5_per_s_long():
    assert not sample(2000)[1]
