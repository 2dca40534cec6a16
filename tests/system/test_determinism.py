"""Two runs of a scenario give byte-identical result files (separate processes, fresh builds of
the per-run SSP copy included)."""
from __future__ import annotations

import subprocess
import sys

import pytest


def run(ssp, out, *args):
    p = subprocess.run([sys.executable, "-m", "wallmo", "run", *args, "--ssp", str(ssp), "--out", str(out)],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    return out


@pytest.mark.parametrize("args", [["lift", "--strategy", "paper"],
                                  ["slide", "--strategy", "robust", "--payload", "130"],
                                  ["move", "--set", "alpha=-0.7"]],       # a per-run joystick FMU copy
                         ids=["lift-paper", "slide-robust-130kg", "move-custom-stick"])
def test_two_runs_give_byte_identical_csvs(built, tmp_path, args):
    a = run(built["ssp"], tmp_path / "a", *args)
    b = run(built["ssp"], tmp_path / "b", *args)
    for name in ("results.csv", "results.units.csv", "summary.json"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    assert len((a / "results.csv").read_bytes()) > 10_000
