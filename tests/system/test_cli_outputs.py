"""The command line's outputs as a user meets them: `wallmo` in a subprocess, files on disk."""
from __future__ import annotations

import hashlib
import json
import os
import re
import subprocess
import sys
import zipfile

import numpy as np
import pytest

from tests.system.test_cli_errors import one_line_error, wallmo
from wallmo.system.masters.run import read_csv


def run_ok(*args, **kw):
    p = wallmo(*args, **kw)
    assert p.returncode == 0, (p.stdout, p.stderr)
    assert "Traceback" not in p.stderr
    return p


def strict_json(path):
    """``path`` parsed as strict JSON: Infinity, -Infinity and NaN are refused."""
    def refuse(name):
        raise ValueError(f"{path}: {name} is not JSON")
    return json.loads(path.read_text(), parse_constant=refuse)


# -- parameters given as docs/scenarios.md lists them ------------------------------------------------

def test_set_step_and_stop_time(built, tmp_path):
    out = tmp_path / "o"
    run_ok("run", "lift", "--set", "step=0.002", "--set", "stop_time=0.1", "--ssp", str(built["ssp"]),
           "--out", str(out))
    data = read_csv(out / "results.csv")
    assert len(data) == 50 and data["time"][-1] == 0.1
    used = strict_json(out / "summary.json")["provenance"]["parameters"]
    assert used["step"] == 0.002 and used["stop_time"] == 0.1


def test_an_option_and_set_of_the_same_name_are_refused(built, tmp_path):
    one_line_error(wallmo("run", "lift", "--step", "0.002", "--set", "step=0.001", "--ssp", str(built["ssp"]),
                          "--out", str(tmp_path)), "step is already given by --step")


def test_q0_pasted_from_wallmo_scenarios(built, tmp_path):
    """`wallmo scenarios` prints q0=(1.1, 0.8, 0.4708): that text is a value --set takes."""
    listing = run_ok("scenarios").stdout
    q0 = re.search(r"^lift: q0=(\([^)]*\))", listing, re.M).group(1)
    run_ok("run", "lift", "--set", f"q0={q0}", "--stop-time", "0.01", "--ssp", str(built["ssp"]),
           "--out", str(tmp_path))
    assert strict_json(tmp_path / "summary.json")["provenance"]["parameters"]["q0"] == [1.1, 0.8, 0.4708]


@pytest.mark.parametrize("args, texts", [
    (["--step", "0"], ["step = 0.0 is not allowed; need a number > 0 [s]"]),
    (["--step", "-0.001"], ["step = -0.001 is not allowed; need a number > 0 [s]"]),
    (["--step", "nan"], ["step = nan is not allowed"]),
    (["--s-max", "0.2"], ["scenario 'install': s_max = 0.2 is not allowed; need 3 numbers > 0"]),
    (["--set", "seat_y=abc"], ["seat_y = 'abc' is not allowed; need a number [m]"]),
    (["--set", "ramp=0"], ["ramp = 0 is not allowed; need a number > 0 [s]"]),
    (["--set", "q0=(1.0, 0.8)"], ["q0 = (1.0, 0.8) is not allowed; need 3 numbers [rad, m, rad]"]),
    (["--stop-time", "0.1004"], ["stop time 0.1004 s is not a whole number of steps of 0.001 s: "
                                 "use 0.1 s or 0.101 s"]),
])
def test_a_bad_value_names_parameter_value_and_what_is_allowed(built, tmp_path, args, texts):
    one_line_error(wallmo("run", "install", *args, "--ssp", str(built["ssp"]), "--out", str(tmp_path / "o")),
                   *texts)
    assert not (tmp_path / "o" / "summary.json").exists()


def test_cut_off_ssd_is_a_problem_with_file_and_line(built, tmp_path):
    ssp = tmp_path / "cut.ssp"
    with zipfile.ZipFile(built["ssp"]) as z, zipfile.ZipFile(ssp, "w") as out:
        for info in z.infolist():
            data = z.read(info)
            out.writestr(info, data[: len(data) // 2] if info.filename == "SystemStructure.ssd" else data)
    p = wallmo("check", str(ssp))
    assert p.returncode == 1 and "Traceback" not in p.stderr + p.stdout, p.stderr
    assert re.search(r"cut.ssp: SystemStructure.ssd line \d+: not well-formed XML", p.stdout), p.stdout
    one_line_error(wallmo("run", "lift", "--ssp", str(ssp), "--out", str(tmp_path / "o")),
                   "cut.ssp is inconsistent: SystemStructure.ssd line", "not well-formed XML")


# -- results a program reads ------------------------------------------------------------------

def test_summary_json_is_strict_json_and_says_what_produced_it(built, tmp_path):
    """robust never reaches 0.3 m in the 0.25 s Lift: null, not Infinity."""
    run_ok("run", "lift", "--strategy", "robust", "--ssp", str(built["ssp"]), "--out", str(tmp_path))
    doc = strict_json(tmp_path / "summary.json")
    assert doc["robust"]["lift_time_0.3m_s"] is None
    prov = doc["provenance"]
    assert prov["scenario"] == "lift" and prov["strategies"] == ["robust"] and prov["master"] == "fmpy"
    assert prov["ssp"] == {"file": "WallMo.ssp", "sha256": hashlib.sha256(built["ssp"].read_bytes()).hexdigest()}
    from importlib.metadata import version
    assert prov["wallmo_version"] == version("wallmo")
    used = prov["parameters"]
    assert used == {"payload": 90.0, "q0": [1.1, 0.8, 0.4708], "s_max": [0.1, 0.1, 3.0], "step": 0.001,
                    "stop_time": 0.25, "h_int": 0.001}
    assert prov["fmu_parameters"]["robust"]["controller.strategy"] == 2
    assert prov["fmu_parameters"]["robust"]["plant.payload"] == 90.0


@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o027, 0o640)])
def test_output_files_follow_the_umask(built, tmp_path, umask, mode):
    out = tmp_path / "o"
    p = subprocess.run([sys.executable, "-m", "wallmo", "run", "lift", "--stop-time", "0.01",
                        "--ssp", str(built["ssp"]), "--out", str(out)], capture_output=True, text=True,
                       timeout=300, preexec_fn=lambda: os.umask(umask))
    assert p.returncode == 0, p.stderr
    modes = {f.name: f.stat().st_mode & 0o777 for f in out.iterdir()}
    assert modes == {name: mode for name in modes} and "results.csv" in modes, modes


def test_time_column_has_no_float_noise(built, tmp_path):
    run_ok("run", "lift", "--ssp", str(built["ssp"]), "--out", str(tmp_path))
    times = [line.split(",", 1)[0] for line in (tmp_path / "results.csv").read_text().splitlines()[1:]]
    assert times == [repr(round(k * 1e-3, 3)) for k in range(1, 251)]
    assert "0.204" in times and not [t for t in times if len(t.split(".")[1]) > 3]
    assert strict_json(tmp_path / "summary.json")["nominal"]["duration_s"] == 0.25


def test_install_duration_is_the_rounded_stop_time(built, tmp_path):
    p = run_ok("run", "install", "--ssp", str(built["ssp"]), "--out", str(tmp_path))
    assert strict_json(tmp_path / "summary.json")["nominal"]["duration_s"] == 5.802
    assert "stop time 5.802 s" in p.stdout.splitlines()[0]


def test_a_second_run_removes_what_the_first_left(built, tmp_path):
    """compare then run into one folder: only the run's files are left (and the user's own)."""
    out = tmp_path / "o"
    run_ok("compare", "lift", "--stop-time", "0.01", "--ssp", str(built["ssp"]), "--out", str(out))
    (out / "notes.txt").write_text("mine\n")
    assert (out / "compare.png").is_file() and (out / "results_paper.csv").is_file()
    run_ok("run", "lift", "--stop-time", "0.01", "--ssp", str(built["ssp"]), "--out", str(out))
    assert sorted(f.name for f in out.iterdir()) == ["joints.png", "notes.txt", "results.csv",
                                                     "results.units.csv", "summary.json", "tracking.png"]


def test_reference_is_undefined_before_the_controllers_first(built, tmp_path):
    """The controller holds its first step (the master's inputs are 0.0 then): row t = h has no
    reference, which the CSV says (NaN) instead of a reference at (0, 0)."""
    run_ok("run", "install", "--stop-time", "0.005", "--ssp", str(built["ssp"]), "--out", str(tmp_path))
    data = read_csv(tmp_path / "results.csv")
    for f in ("x_ref", "y_ref", "theta_ref"):
        assert np.isnan(data[f][0]) and np.all(np.isfinite(data[f][1:])), f
    assert data["x_ref"][1] == pytest.approx(data["x"][0], abs=1e-9)
    assert strict_json(tmp_path / "summary.json")["nominal"]["nan_values"] == 0


# -- features ---------------------------------------------------------------------------------

def write_profile(path, rows):
    path.write_text("time,mode,alpha,knob\n" + "".join(",".join(map(str, r)) + "\n" for r in rows))
    return path


def test_run_with_a_joystick_profile(built, tmp_path):
    profile = write_profile(tmp_path / "stick.csv", [(0.0, 3, 0.0, 1.0), (0.02, 3, 0.5, 1.0), (0.03, 3, 0.5, 1.0)])
    out = tmp_path / "o"
    run_ok("run", "lift", "--profile", str(profile), "--ssp", str(built["ssp"]), "--out", str(out))
    data = read_csv(out / "results.csv")
    assert len(data) == 30                          # to the profile's last row
    assert data["alpha"][9] == pytest.approx(0.25) and data["alpha"][-1] == pytest.approx(0.5)
    prov = strict_json(out / "summary.json")["provenance"]
    assert prov["parameters"]["profile"] == str(profile)
    assert prov["profile_sha256"] == hashlib.sha256(profile.read_bytes()).hexdigest()


def test_compare_with_a_joystick_profile(built, tmp_path):
    profile = write_profile(tmp_path / "stick.csv", [(0.0, 3, 0.0, 1.0), (0.03, 3, 1.0, 1.0)])
    run_ok("compare", "lift", "--profile", str(profile), "--ssp", str(built["ssp"]), "--out", str(tmp_path))
    for name in ("nominal", "paper", "robust"):
        assert read_csv(tmp_path / f"results_{name}.csv")["alpha"][-1] == 1.0


@pytest.mark.parametrize("command", ["run", "compare", "sweep"])
def test_a_bad_profile_is_its_file_and_line(built, tmp_path, command):
    profile = write_profile(tmp_path / "bad.csv", [(0.0, 3, 0.0, 1.0), (0.0, 3, 0.5, 1.0)])
    args = [command] + ([] if command == "sweep" else ["lift"])
    one_line_error(wallmo(*args, "--profile", str(profile), "--ssp", str(built["ssp"]), "--out", str(tmp_path / "o")),
                   f"{profile}:3: time = 0.0 s does not increase")


def test_internal_step_follows_the_step(built, tmp_path):
    """--step 5 ms without --h-int: h_int is min(step, 1 ms), so the run goes."""
    run_ok("run", "lift", "--step", "0.005", "--ssp", str(built["ssp"]), "--out", str(tmp_path))
    used = strict_json(tmp_path / "summary.json")["provenance"]["parameters"]
    assert used["h_int"] == 0.001 and used["step"] == 0.005
    run_ok("run", "lift", "--step", "0.0005", "--stop-time", "0.01", "--ssp", str(built["ssp"]),
           "--out", str(tmp_path))
    assert strict_json(tmp_path / "summary.json")["provenance"]["parameters"]["h_int"] == 0.0005


@pytest.mark.parametrize("command", ["run", "compare", "sweep"])
def test_help_documents_h_int_master_and_profile(command):
    text = " ".join(run_ok(command, "--help").stdout.split())
    assert "--h-int H" in text and "min(step, 1 ms)" in text
    assert "--master {fmpy,libcosim}" in text and "--profile FILE.csv" in text


@pytest.mark.parametrize("command", ["run", "compare", "sweep"])
def test_help_gives_the_ranges_and_limits(command):
    text = " ".join(run_ok(command, "--help").stdout.split())
    assert "RK4 step [s], in [1e-06, 0.002]" in text
    if command != "sweep":
        assert "at most 1,000,000 steps" in text
    if command == "run":
        assert "--strategy {nominal,paper,robust} the controller's strategy (default: nominal)" in text


def test_sweep_help_lists_only_the_options_sweep_has():
    """Its --profile does not promise a --stop-time it does not take, nor does it list --fmu."""
    text = run_ok("sweep", "--help").stdout
    assert "--stop-time" not in text and "--fmu" not in text
    assert "each case lasts to its last row" in " ".join(text.split())


def test_scenarios_prints_each_default_as_the_run_takes_it(built, tmp_path):
    """No "None": a default computed from the others is shown as its value, an unset one as "-",
    which --set reads back."""
    listing = run_ok("scenarios").stdout
    assert "None" not in listing
    lines = {line.split(": ", 1)[0]: line for line in listing.splitlines()}
    assert "s_max=3.0," in lines["lift"] and "h_int=0.001," in lines["lift"] and "hold=-," in lines["lift"]
    assert "stop_time=5.802," in lines["install"] and "s_max=-," in lines["hold"]
    run_ok("run", "lift", "--set", "hold=-", "--stop-time", "0.01", "--ssp", str(built["ssp"]), "--out", str(tmp_path))
    assert strict_json(tmp_path / "summary.json")["provenance"]["parameters"]["hold"] is None


def test_operator_summary_rows_are_labelled_by_their_scenario(built, tmp_path):
    out = run_ok("run", "operator", "--strategy", "robust", "--ssp", str(built["ssp"]), "--out", str(tmp_path)).stdout
    assert "operator: panel top from its rail target [mm]" in out and "operator: targets hit" in out
    assert "install:" not in out


def test_build_says_what_it_rebuilt_or_that_all_is_up_to_date():
    run_ok("build")
    lines = run_ok("build").stdout.splitlines()
    assert lines[-1].startswith("up to date: nothing to rebuild in ") and lines[-1].endswith("build")
    # and which core modules each FMU bundles: the plant only the arm's
    assert ("WallMoPlant.fmu bundles the core modules robot, robot.drives, robot.dynamics, robot.kinematics, "
            "robot.params, robot.plant, robot.state") in lines


def test_compare_takes_the_master(built, tmp_path):
    pytest.importorskip("libcosimpy")
    p = run_ok("compare", "lift", "--master", "libcosim", "--stop-time", "0.02", "--ssp", str(built["ssp"]),
               "--out", str(tmp_path))
    assert "libcosim master" in p.stdout.splitlines()[0]
    assert strict_json(tmp_path / "summary.json")["provenance"]["master"] == "libcosim"


def on_terminal(args) -> tuple[int, str]:
    """(exit status, what appeared) of ``args`` run with stderr on a 100-column terminal."""
    import fcntl
    import pty
    import struct
    import termios

    leader, follower = pty.openpty()
    fcntl.ioctl(follower, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))
    p = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=follower)
    os.close(follower)
    seen = b""
    while True:
        try:
            chunk = os.read(leader, 4096)
        except OSError:             # the terminal closed: the process ended
            break
        if not chunk:
            break
        seen += chunk
    os.close(leader)
    return p.wait(timeout=300), seen.decode(errors="replace")


def test_progress_bar_on_a_terminal_only(built, tmp_path):
    """A bar on a terminal's stderr; nothing extra when stderr is a pipe."""
    args = [sys.executable, "-m", "wallmo", "run", "lift", "--ssp", str(built["ssp"]), "--out", str(tmp_path)]
    piped = subprocess.run(args, capture_output=True, text=True, timeout=300)
    assert piped.returncode == 0 and piped.stderr == ""
    status, text = on_terminal(args)
    assert status == 0
    assert "lift:" in text and "step/s" in text and "/250" in text, text


@pytest.mark.parametrize("command", [["run", "lift"], ["compare", "lift", "--stop-time", "0.01"]])
def test_closed_stdout_stops_the_printing_not_the_run(built, tmp_path, command):
    """`wallmo run | head -1`: no "Broken pipe", the outputs written, the run's own status."""
    p = subprocess.Popen([sys.executable, "-m", "wallmo", *command, "--ssp", str(built["ssp"]),
                          "--out", str(tmp_path)], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    p.stdout.close()                                # the reader is gone before the first line
    stderr = p.stderr.read().decode()
    assert p.wait(timeout=300) == 0, stderr
    assert stderr == ""
    assert strict_json(tmp_path / "summary.json")["provenance"]["scenario"] == "lift"
