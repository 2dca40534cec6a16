"""A 10-minute operator session on the three FMUs (long test): random but seeded stick
profile (tests/profiles.py), payload and path speeds drawn from the same seed, one session
per strategy.  It must finish with no NaN, no joint at an end stop, the reference inside
Table 3's limits, efforts within their limits, and no memory growth (RSS sampled every
simulated minute).  The numbers are printed (run with -s)."""
from __future__ import annotations

import math
import random
import time

import pytest
from fmpy import extract

from wallmo.control.controller import STRATEGY_IDS
from wallmo.robot.kinematics import inverse
from wallmo.robot.params import DEFAULT, PAYLOAD_RANGE

from ..profiles import FmuSystem, random_scenario

SEED = 6                     # fixed before the first run, not tuned
MINUTES = 10
H = 1e-3


def memory_kb() -> dict:
    fields = dict(line.split(":", 1) for line in open("/proc/self/status"))
    return {k: int(fields[k].split()[0]) for k in ("VmRSS", "VmHWM")}


@pytest.mark.long
@pytest.mark.parametrize("strategy", sorted(STRATEGY_IDS))
def test_ten_minute_session(built, tmp_path, strategy):
    rng = random.Random(f"{SEED}-{strategy}")
    payload = rng.uniform(*PAYLOAD_RANGE)
    sc = random_scenario(rng, MINUTES * 60.0, payload)
    csv = tmp_path / "session.csv"
    sc.profile.to_csv(csv)
    unzipped = {m: extract(str(built[m]), str(tmp_path / m)) for m in ("WallMoPlant", "WallMoController",
                                                                       "WallMoJoystick")}
    system = FmuSystem(built, unzipped,
                       {"q1_0": sc.q0[0], "q2_0": sc.q0[1], "q3_0": sc.q0[2], "payload": payload},
                       {"strategy": STRATEGY_IDS[strategy], "s_max_move": sc.s_max[0],
                        "s_max_slide": sc.s_max[1], "s_max_lift": sc.s_max[2]}, csv)
    n = int(round(sc.stop_time / H))
    per_minute = int(round(60.0 / H))
    rss, nan, stops, ref_out = [], 0, 0, 0
    clearance = [math.inf] * 3
    effort = [0.0] * 3
    moving = 0
    t0 = time.monotonic()
    try:
        for k in range(n):
            out = system.step(H)
            for name, value in out.items():
                if isinstance(value, float) and math.isnan(value):
                    nan += 1
            q = (out["q1"], out["q2"], out["q3"])
            for i in range(3):
                clearance[i] = min(clearance[i], q[i] - DEFAULT.q_min[i], DEFAULT.q_max[i] - q[i])
                effort[i] = max(effort[i], abs(out[f"tau{i + 1}"]) / DEFAULT.tau_max[i])
            stops += any(out[f"stop{i}"] for i in (1, 2, 3))
            moving += out["s_dot"] != 0.0
            ref = (out["x_ref"], out["y_ref"], out["theta_ref"])
            if ref != (0.0, 0.0, 0.0):
                try:
                    inverse(ref)
                except ValueError:
                    ref_out += 1
            if (k + 1) % per_minute == 0:
                rss.append(memory_kb())
    finally:
        system.free()
    wall = time.monotonic() - t0
    print(f"\n{strategy}: {n * H:.1f} s simulated in {wall:.0f} s, payload {payload:.1f} kg, "
          f"q0 {[round(v, 4) for v in sc.q0]}, s_max {[round(v, 3) for v in sc.s_max]}, "
          f"{len(sc.profile.time)} profile rows, path moving {moving * H:.0f} s; NaN {nan}, "
          f"end-stop samples {stops}, reference past a limit {ref_out}, smallest clearance "
          f"{[round(c, 5) for c in clearance]} (rad, m, rad), largest effort "
          f"{[round(e, 3) for e in effort]} of the limits; RSS per minute (kB) "
          f"{[m['VmRSS'] for m in rss]}, peak RSS {rss[-1]['VmHWM']} kB")
    assert nan == 0 and stops == 0 and ref_out == 0
    assert max(effort) <= 1.0 + 1e-12
    assert rss[-1]["VmRSS"] - rss[0]["VmRSS"] < 4096          # kB: no growth after the first minute
