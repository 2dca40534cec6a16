"""Every documented option and `--set` name with a bad value: one line on stderr, no traceback,
exit status 1 for a value the run refuses and 2 for options that cannot be parsed (argparse)."""
from __future__ import annotations

import subprocess
import sys

import pytest

from wallmo.operation import scenarios

RUN = ["run", "lift"]
INSTALL = ["run", "install"]

#: (arguments, exit status, text the one line holds)
CASES = [
    (RUN + ["--strategy", "nope"], 2, "argument --strategy: invalid choice: 'nope'"),
    (RUN + ["--master", "nope"], 2, "argument --master: invalid choice: 'nope'"),
    (RUN + ["--step", "abc"], 2, "argument --step: invalid float value: 'abc'"),
    (RUN + ["--step", "0"], 1, "step = 0.0 is not allowed; need a number > 0 [s]"),
    (RUN + ["--step", "-1"], 1, "step = -1.0 is not allowed"),
    (RUN + ["--step", "inf"], 1, "step = inf is not allowed"),
    (RUN + ["--stop-time", "abc"], 2, "argument --stop-time: invalid float value"),
    (RUN + ["--stop-time", "0"], 1, "stop_time = 0.0 is not allowed; need a number > 0 [s]"),
    (RUN + ["--stop-time", "0.1004"], 1, "not a whole number of steps of 0.001 s"),
    (RUN + ["--h-int", "abc"], 2, "argument --h-int: invalid float value"),
    (RUN + ["--stop-time", "1e9"], 1, "stop time 1e+09 s is 1e+12 steps of 0.001 s, more than the "
     "1,000,000 a run may take (1000 s at this step)"),
    (RUN + ["--h-int", "0"], 1, "h_int = 0.0 is not allowed; need a number in [1e-06, 0.002] [s]"),
    (RUN + ["--h-int", "0.005"], 1, "h_int = 0.005 is not allowed; need a number in [1e-06, 0.002] [s]"),
    (RUN + ["--payload", "abc"], 2, "argument --payload: invalid float value"),
    (RUN + ["--payload", "500"], 1, "payload = 500.0 kg is outside the allowed range [40, 130] kg"),
    (RUN + ["--payload", "nan"], 1, "payload = nan is not allowed; need a number [kg]"),
    (RUN + ["--s-max", "abc"], 2, "argument --s-max: invalid float value"),
    (RUN + ["--s-max", "0"], 1, "s_max = 0.0 is not allowed; need a number > 0"),
    (INSTALL + ["--s-max", "0.2"], 1, "s_max = 0.2 is not allowed; need 3 numbers > 0"),
    (RUN + ["--profile", "missing.csv"], 1, "missing.csv: cannot read joystick profile"),
    (RUN + ["--ssp", "missing.ssp"], 1, "missing.ssp: no such SSP file"),
    (RUN + ["--out", "/proc/wallmo_out"], 1, "cannot write to the output folder /proc/wallmo_out"),
    (["run", "nope"], 1, "unknown scenario 'nope'"),
    (RUN + ["--set", "novalue"], 1, "--set 'novalue': expected NAME=VALUE"),
    (RUN + ["--set", "=3"], 1, "--set '=3': expected NAME=VALUE"),
    (RUN + ["--set", "speed=3"], 1, "scenario 'lift' has no parameter(s) speed"),
    (RUN + ["--set", "q0=3"], 1, "q0 = 3 is not allowed; need 3 numbers [rad, m, rad]"),
    (RUN + ["--set", "q0=[1, 2]"], 1, "q0 = [1, 2] is not allowed"),
    (RUN + ["--set", "q0=[2, 0.8, 0.4]"], 1, "q1 = 2 rad is outside the joint range"),
    (RUN + ["--set", "payload=abc"], 1, "payload = 'abc' is not allowed; need a number [kg]"),
    (RUN + ["--set", "s_max=fast"], 1, "s_max = 'fast' is not allowed"),
    (INSTALL + ["--set", "s_max=[1, 2]"], 1, "s_max = [1, 2] is not allowed; need 3 numbers > 0"),
    (RUN + ["--set", "step=abc"], 1, "step = 'abc' is not allowed"),
    (RUN + ["--set", "stop_time=-1"], 1, "stop_time = -1 is not allowed"),
    (RUN + ["--set", "h_int=abc"], 1, "h_int = 'abc' is not allowed"),
    (RUN + ["--set", "ramp=-1"], 1, "ramp = -1 is not allowed; need a number > 0 [s]"),
    (RUN + ["--set", "alpha=2"], 1, "alpha = 2 is not allowed; need a number in [-1, 1]"),
    (RUN + ["--set", "knob=-0.5"], 1, "knob = -0.5 is not allowed; need a number in [0, 1]"),
    (RUN + ["--set", "hold=-1"], 1, "hold = -1 is not allowed; need a number >= 0 [s], or null"),
    (INSTALL + ["--set", "rail_x=abc"], 1, "rail_x = 'abc' is not allowed; need a number [m]"),
    (INSTALL + ["--set", "seat_y=abc"], 1, "seat_y = 'abc' is not allowed; need a number [m]"),
    (INSTALL + ["--set", "pause=-1"], 1, "pause = -1 is not allowed; need a number >= 0 [s]"),
    (["run", "operator", "--set", "reaction_delay=5"], 1,
     "reaction_delay = 5 is not allowed; need a number in [0, 2] [s]"),
    (INSTALL + ["--set", "setpoint_mode=2"], 1,
     "setpoint_mode = 2 is not allowed; need a drive setpoint mode: 0 (held), 1 (interpolated)"),
    (INSTALL + ["--set", "alpha=1"], 1, "scenario 'install' has no parameter(s) alpha"),
    (["compare", "nope"], 1, "unknown scenario 'nope'"),
    (["compare", "lift", "--strategy", "paper"], 2,
     "wallmo compare: error: unrecognized arguments: --strategy paper (see `wallmo compare --help`)"),
    (RUN + ["--paylaod", "3"], 2, "wallmo run: error: unrecognized arguments: --paylaod 3 (see `wallmo run --help`)"),
    (["compare", "lift", "--step", "0"], 1, "step = 0.0 is not allowed"),
    (["sweep", "--scenario", "nope"], 2, "argument --scenario: invalid choice: 'nope'"),
    (["sweep", "--strategy", "nope"], 2, "argument --strategy: invalid choice: 'nope'"),
    (["sweep", "--master", "nope"], 2, "argument --master: invalid choice: 'nope'"),
    (["sweep", "--payload", "abc"], 2, "argument --payload: invalid float value"),
    (["sweep", "--payload", "nan"], 1, "payload = nan is not allowed"),
    (["sweep", "--payloads", "0"], 1, "need at least 1 payload, got 0"),
    (["sweep", "--step", "0"], 1, "step = 0.0 is not allowed"),
    (["sweep", "--h-int", "-1"], 1, "h_int = -1.0 is not allowed; need a number in [1e-06, 0.002] [s]"),
    (["sweep", "--stop-time", "1"], 2, "wallmo sweep: error: unrecognized arguments: --stop-time 1"),
    (["sweep", "--sample", "0"], 1, "--sample 0: need at least 1 case"),
    (["sweep", "--seed", "abc"], 2, "argument --seed: invalid int value"),
    (["sweep", "--workers", "0"], 1, "--workers 0: need at least 1 worker process"),
    (["sweep", "--profile", "missing.csv"], 1, "missing.csv: cannot read joystick profile"),
    (["sweep", "--ssp", "missing.ssp"], 1, "missing.ssp: no such SSP file"),
    (["check", "missing.ssp"], 1, "missing.ssp: no such file"),
    (["check"], 2, "the following arguments are required: ssp_file"),
    (["study", "--ssp", "missing.ssp"], 1, "missing.ssp: no such SSP file"),
    (["scenarios", "extra"], 2, "unrecognized arguments: extra (see `wallmo scenarios --help`)"),
    (["nope"], 2, "argument command: invalid choice: 'nope'"),
]


def test_every_set_name_is_tried():
    """Each parameter a scenario takes (`wallmo scenarios`) has a bad-value case above."""
    names = {k for b in scenarios.BUILDERS.values() for k in __import__("inspect").signature(b).parameters}
    tried = {a.split("=", 1)[0] for args, _, _ in CASES for a in args if "=" in a and not a.startswith("=")}
    assert names <= tried, names - tried


@pytest.mark.parametrize("args, status, text", CASES, ids=[" ".join(c[0]) for c in CASES])
def test_bad_value_is_one_line(built, tmp_path, args, status, text):
    command = args[0]
    extra = []
    if command in ("run", "compare", "sweep", "study") and "--ssp" not in args:
        extra += ["--ssp", str(built["ssp"])]
    if command in ("run", "compare", "sweep", "study") and "--out" not in args:
        extra += ["--out", str(tmp_path / "out")]
    p = subprocess.run([sys.executable, "-m", "wallmo", *args, *extra], capture_output=True, text=True,
                       timeout=300, cwd=tmp_path)
    assert p.returncode == status, (p.returncode, p.stdout, p.stderr)
    assert "Traceback" not in p.stderr + p.stdout
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1, p.stderr
    assert lines[0].startswith("wallmo: error: " if status == 1 else "wallmo"), lines[0]
    assert ": error: " in lines[0] and text in lines[0], lines[0]
    if status == 2:
        assert "--help" in lines[0]                 # where the usage is
    assert not (tmp_path / "out").exists()          # a refused run leaves no empty folder
