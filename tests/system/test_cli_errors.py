"""The command line on bad input: one clear line on stderr, exit status 1, never a traceback;
results written so that an interrupted run leaves nothing that looks complete; Ctrl-C in every
phase, sent when the command reaches it (tests/system/sigint_at.py), never after a sleep."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from wallmo.system.masters import run as run_mod

#: The checkout: the folder ``python -m tests.system.sigint_at`` runs in.
ROOT = Path(__file__).resolve().parents[2]


def wallmo(*args, cwd=None, timeout=300):
    return subprocess.run([sys.executable, "-m", "wallmo", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=timeout)


def one_line_error(p, *texts):
    """``p`` failed with status 1 and exactly one line on stderr naming every text."""
    assert p.returncode == 1, (p.returncode, p.stdout, p.stderr)
    assert "Traceback" not in p.stderr and "Traceback" not in p.stdout
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("wallmo: error: "), p.stderr
    for text in texts:
        assert text in lines[0], (text, lines[0])
    return lines[0]


def copy_ssp(src, dest, drop=(), replace=None):
    """A copy of the SSP ``src`` without the members ``drop`` and with ``replace`` {name: bytes}."""
    replace = replace or {}
    with zipfile.ZipFile(src) as z, zipfile.ZipFile(dest, "w") as out:
        for info in z.infolist():
            if info.filename not in drop:
                out.writestr(info, replace.get(info.filename, z.read(info)))
    return dest


@pytest.fixture(scope="module")
def broken(built, tmp_path_factory):
    """Broken SSPs: an FMU missing, an FMU that is not a zip, not a zip at all, truncated."""
    d = tmp_path_factory.mktemp("broken")
    ssp = built["ssp"]
    data = ssp.read_bytes()
    (d / "corrupt.ssp").write_bytes(b"PK\x03\x04 not really a zip " * 20)
    (d / "truncated.ssp").write_bytes(data[: len(data) // 2])
    return {
        "no_fmu": copy_ssp(ssp, d / "no_fmu.ssp", drop=("resources/WallMoPlant.fmu",)),
        "bad_fmu": copy_ssp(ssp, d / "bad_fmu.ssp", replace={"resources/WallMoController.fmu": b"garbage"}),
        "no_ssd": copy_ssp(ssp, d / "no_ssd.ssp", drop=("SystemStructure.ssd",)),
        "corrupt": d / "corrupt.ssp",
        "truncated": d / "truncated.ssp",
    }


@pytest.mark.parametrize("case, texts", [
    ("no_fmu", ["no_fmu.ssp is inconsistent: ", "resources/WallMoPlant.fmu is not in the SSP",
                "more: see `wallmo check"]),
    ("bad_fmu", ["bad_fmu.ssp: resources/WallMoController.fmu is not a valid FMU (not a zip archive"]),
    ("no_ssd", ["no_ssd.ssp", "SystemStructure.ssd"]),
    ("corrupt", ["corrupt.ssp: not a zip archive, so not an SSP (corrupt or truncated?): File is not a zip file"]),
    ("truncated", ["truncated.ssp: not a zip archive, so not an SSP (corrupt or truncated?)"]),
])
@pytest.mark.parametrize("command", ["run", "check"])
def test_broken_ssp_is_one_line(broken, tmp_path, command, case, texts):
    args = ["run", "lift", "--ssp", str(broken[case]), "--out", str(tmp_path / "o")] if command == "run" \
        else ["check", str(broken[case])]
    p = wallmo(*args)
    if command == "check" and case in ("no_fmu", "bad_fmu", "no_ssd") and p.stdout:
        # check lists every problem on stdout, one per line, and ends with the count
        assert p.returncode == 1 and "Traceback" not in p.stderr + p.stdout
        assert p.stdout.strip().splitlines()[-1].endswith("problem(s)")
        assert any(texts[-1] in line or texts[0].split(" is ")[0] in line for line in p.stdout.splitlines())
        return
    one_line_error(p, *(texts if command == "run" else texts[:1]))
    assert not (tmp_path / "o" / "results.csv").exists()


@pytest.mark.parametrize("args, texts", [
    (["run", "nope"], ["unknown scenario 'nope'; known: hold, lift, slide, move, install"]),
    (["run", "lift", "--set", "speed=3"], ["scenario 'lift' has no parameter(s) speed; known: "]),
    (["run", "lift", "--set", "q0=3"], ["scenario 'lift': q0 = 3 is not allowed; need 3 numbers [rad, m, rad]"]),
    (["run", "lift", "--set", "q0=[2, 0.8, 0.4]"], ["q1 = 2 rad is outside the joint range"]),
    (["run", "lift", "--payload", "500"],
     ["wallmo: error: WallMoPlant 'plant': error: payload = 500.0 kg is outside the allowed range "
      "[40, 130] kg (before the first step)"]),
    (["run", "lift", "--set", "novalue"], ["--set 'novalue': expected NAME=VALUE"]),
    (["compare", "nope"], ["unknown scenario 'nope'"]),
])
def test_unknown_scenario_or_parameter_is_one_line(built, tmp_path, args, texts):
    one_line_error(wallmo(*args, "--ssp", str(built["ssp"]), "--out", str(tmp_path / "o")), *texts)


@pytest.mark.parametrize("member", ["../x.txt", "/tmp/x.txt", "resources/../../x.txt"])
@pytest.mark.parametrize("command", ["run", "check"])
def test_an_ssp_member_leaving_its_folder_is_refused(built, tmp_path, command, member):
    ssp = copy_ssp(built["ssp"], tmp_path / "escape.ssp")
    with zipfile.ZipFile(ssp, "a") as z:
        z.writestr(zipfile.ZipInfo(member), b"outside")
    with zipfile.ZipFile(ssp) as z:
        assert member in z.namelist()
    text = f"{member}: an archive member whose path leaves the SSP's folder"
    if command == "check":
        p = wallmo("check", str(ssp))
        assert p.returncode == 1 and "Traceback" not in p.stdout + p.stderr
        assert p.stdout.splitlines() == [f"{ssp}: {text} (absolute or with '..'); refusing to unpack it",
                                         f"{ssp}: 1 problem(s)"]
    else:
        one_line_error(wallmo("run", "lift", "--ssp", str(ssp), "--out", str(tmp_path / "o")),
                       f"escape.ssp is inconsistent: {text}")
        assert not (tmp_path / "o").exists()


def test_an_out_of_range_value_in_a_parameter_set_has_no_float_noise(built, tmp_path):
    ssv = "resources/lift.ssv"
    with zipfile.ZipFile(built["ssp"]) as z:
        text = z.read(ssv).decode()
    start = text.index('name="plant.q3_0"')
    value = text.index('value="', start) + len('value="')
    edited = text[:value] + "2.0707963267948966" + text[text.index('"', value):]
    ssp = copy_ssp(built["ssp"], tmp_path / "noisy.ssp", replace={ssv: edited.encode()})
    p = wallmo("check", str(ssp))
    assert p.returncode == 1
    assert "plant.q3_0 = 2.0708 is outside plant.q3_0's range [0, 1.5708]" in p.stdout, p.stdout
    assert "2.0707963267948966" not in p.stdout


def test_a_refused_value_names_the_component_without_the_fmi_plumbing(built, tmp_path):
    line = one_line_error(wallmo("run", "lift", "--payload", "500", "--ssp", str(built["ssp"]),
                                 "--out", str(tmp_path / "o")), "'plant'", "payload = 500.0 kg")
    assert "fmi2" not in line and "status" not in line and "after 0 of" not in line


@pytest.mark.parametrize("name, text", [
    ("not_a_zip.fmu", "not_a_zip.fmu: not a zip archive, so not an FMU (corrupt or truncated?)"),
    ("truncated.fmu", "truncated.fmu: not a zip archive, so not an FMU (corrupt or truncated?)"),
    ("no_md.fmu", "no_md.fmu: not an FMU: the archive has no modelDescription.xml (for the controller)"),
])
@pytest.mark.parametrize("command", ["run", "check"])
def test_a_file_that_is_not_an_fmu_is_one_line(built, bad_fmus, tmp_path, command, name, text):
    fmu = f"controller={bad_fmus / name}"
    args = (["run", "lift", "--ssp", str(built["ssp"]), "--fmu", fmu, "--out", str(tmp_path / "o")]
            if command == "run" else ["check", str(built["ssp"]), "--fmu", fmu])
    one_line_error(wallmo(*args), text)
    assert not (tmp_path / "o").exists()


def test_missing_ssp_is_one_line(tmp_path):
    one_line_error(wallmo("run", "lift", "--ssp", str(tmp_path / "missing.ssp"), "--out", str(tmp_path)),
                   "missing.ssp: no such SSP file")
    one_line_error(wallmo("check", str(tmp_path / "missing.ssp")), "missing.ssp: no such file")


@pytest.mark.parametrize("out, text", [
    ("a_file/sub", "Not a directory"),
    ("/proc/wallmo_out", ""),
])
def test_unwritable_output_folder_is_one_line_before_the_run(tmp_path, out, text):
    """Refused before the run reads its SSP: a missing SSP is not what it reports."""
    (tmp_path / "a_file").write_text("not a folder")
    target = str(tmp_path / out) if not out.startswith("/") else out
    p = wallmo("run", "install", "--ssp", str(tmp_path / "missing.ssp"), "--out", target, cwd=tmp_path)
    one_line_error(p, f"cannot write to the output folder {target}: ", text)


def test_outputs_appear_complete_or_not_at_all(tmp_path, monkeypatch):
    """publish_outputs: files are staged, the completion marker goes first and comes back last."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "summary.json").write_text("{}  # an older run\n")
    (out / "notes.txt").write_text("the user's own file\n")

    def write(folder):
        paths = []
        for name in ("results.csv", "tracking.png", "summary.json"):
            (folder / name).write_text(name)
            paths.append(folder / name)
        return paths

    def failing(folder):
        (folder / "results.csv").write_text("half")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_mod.publish_outputs(out, failing)           # interrupted while writing: out untouched
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt", "summary.json"]

    real_replace, moved = os.replace, []

    def interrupted_replace(a, b):
        if moved:
            raise KeyboardInterrupt                     # Ctrl-C after the first file is in place
        moved.append(b)
        real_replace(a, b)

    monkeypatch.setattr(run_mod.os, "replace", interrupted_replace)
    with pytest.raises(KeyboardInterrupt):
        run_mod.publish_outputs(out, write)
    monkeypatch.undo()
    assert not (out / "summary.json").exists()          # no marker: does not look complete
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt", "results.csv"]
    published = run_mod.publish_outputs(out, write)
    assert [p.name for p in published][-1] == "summary.json"
    assert (out / "summary.json").read_text() == "summary.json"
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt", "results.csv", "summary.json",
                                                     "tracking.png"]


def test_results_csv_is_never_half_written(tmp_path, monkeypatch):
    """write_csv writes a temporary file and renames it: a failed write leaves the old file."""
    import numpy as np

    from wallmo.simulation import DTYPE

    path = tmp_path / "results.csv"
    run_mod.write_csv(np.zeros(3, DTYPE), path)
    before = path.read_bytes()

    def broken_writer(*a, **k):
        raise OSError(28, "No space left on device")

    import fmpy.util
    monkeypatch.setattr(fmpy.util, "write_csv", broken_writer)
    with pytest.raises(OSError):
        run_mod.write_csv(np.ones(5, DTYPE), path)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results.csv", "results.units.csv"]


def interrupted_at(phase: str, tmp_path, *args: str) -> subprocess.CompletedProcess:
    """``wallmo ARGS`` with SIGINT sent at ``phase`` (tests/system/sigint_at.py), checked: the
    phase was reached, and the command ended with status 130 and one line, no traceback, no
    crash of the FMUs' native library."""
    mark = tmp_path / "sigint_phase"
    p = subprocess.run([sys.executable, "-m", "tests.system.sigint_at", phase, *args], cwd=ROOT,
                       env={**os.environ, "WALLMO_SIGINT_MARK": str(mark)}, capture_output=True, text=True,
                       timeout=600)
    assert mark.read_text().split() == [phase], (p.stdout, p.stderr)
    assert (p.returncode, p.stderr) == (130, "wallmo: interrupted\n"), (p.returncode, p.stdout, p.stderr)
    assert "Traceback" not in p.stdout
    return p


#: The phases of a run, in order: SIGINT in each (the first is the command line's own parsing,
#: the middle ones in the FMUs' code under fmpy's master, the last after the run was written).
RUN_PHASES = ["parse", "unpack", "instantiate", "initialize", "step", "write", "exit"]


@pytest.mark.parametrize("phase", RUN_PHASES)
def test_ctrl_c_in_every_phase_of_a_run(built, tmp_path, phase):
    """An install run interrupted in each phase: nothing in --out looks complete, except after the
    run was written (its outputs are complete, and kept).  Up to the step it is a 60 s run (10 s
    and more under fmpy, so the signal cannot come after its end); the phases after the run
    come after a short one."""
    out = tmp_path / "out"
    stop = "0.5" if phase in ("write", "exit") else "60"
    interrupted_at(phase, tmp_path, "run", "install", "--ssp", str(built["ssp"]), "--stop-time", stop,
                   "--out", str(out))
    assert (out / "summary.json").exists() == (phase == "exit")
    if phase != "exit":
        assert not (out / "results.csv").exists()


def test_ctrl_c_while_building(tmp_path):
    """In the build (run without --ssp builds first): nothing is built or written by then."""
    interrupted_at("build", tmp_path, "run", "lift", "--stop-time", "0.5", "--out", str(tmp_path / "out"))
    assert not (tmp_path / "out" / "summary.json").exists()


@pytest.mark.parametrize("phase", ["instantiate", "initialize", "step"])
def test_ctrl_c_under_libcosim(built, tmp_path, phase):
    """libcosim calls the FMUs from its own threads while stepping: the interrupt waits for
    the step to end."""
    interrupted_at(phase, tmp_path, "run", "install", "--master", "libcosim", "--ssp", str(built["ssp"]),
                   "--stop-time", "60", "--out", str(tmp_path / "out"))
    assert not (tmp_path / "out" / "summary.json").exists()


@pytest.mark.parametrize("phase", ["parse", "step"])
def test_ctrl_c_in_a_compare(built, tmp_path, phase):
    interrupted_at(phase, tmp_path, "compare", "install", "--ssp", str(built["ssp"]), "--stop-time", "60",
                   "--out", str(tmp_path / "out"))
    assert not (tmp_path / "out" / "summary.json").exists()


@pytest.mark.parametrize("phase", ["parse", "step"])
def test_ctrl_c_in_the_study(built, tmp_path, phase):
    """The study's first SSP run interrupted: no report is written (docs/ of the checkout untouched)."""
    interrupted_at(phase, tmp_path, "study", "--ssp", str(built["ssp"]), "--out", str(tmp_path / "docs"))
    assert not (tmp_path / "docs" / "results.md").exists()


def test_ctrl_c_in_wallmo_build(tmp_path):
    interrupted_at("build", tmp_path, "build")


def test_ctrl_c_in_a_python_program_that_runs_the_ssp(built, tmp_path):
    """A Python program calling wallmo.run keeps its own handler: a SIGINT inside an FMU's
    fmi2Instantiate reaches it as KeyboardInterrupt from wallmo.run, not as a failed FMU."""
    code = ("import os, sys; from tests.system import sigint_at\n"
            "sigint_at.as_from_a_terminal(); sigint_at._arm('instantiate'); import wallmo\n"
            "try:\n    wallmo.run('install', ssp=sys.argv[1], stop_time=60)\n"
            "except KeyboardInterrupt:\n    print('KeyboardInterrupt', flush=True)\n"
            "os._exit(0)\n")
    mark = tmp_path / "sigint_phase"
    p = subprocess.run([sys.executable, "-c", code, str(built["ssp"])], cwd=ROOT, capture_output=True,
                       text=True, env={**os.environ, "WALLMO_SIGINT_MARK": str(mark)}, timeout=600)
    assert mark.read_text().split() == ["instantiate"]
    assert (p.returncode, p.stdout, p.stderr) == (0, "KeyboardInterrupt\n", "")


def test_a_failed_fmi_call_reads_cleanly_with_or_without_the_fmus_words():
    """What the FMU said, naming the component, and the call in the detail; when the FMU said
    nothing the call is the message, without fmpy's full stop ("(fatal). at t = ...")."""
    e = Exception("fmi2DoStep failed with status 4 (fatal).")
    assert run_mod.fmu_error(e, "", "", "plant") == ("plant: fmi2DoStep failed with status 4 (fatal)",
                                                      "fmi2DoStep failed with status 4 (fatal)")
    said, call = run_mod.fmu_error(e, "WallMoPlant 'plant': error: q2 = 3 m is outside its range\n", "", "plant")
    assert (said, call) == ("WallMoPlant 'plant': error: q2 = 3 m is outside its range",
                            "fmi2DoStep failed with status 4 (fatal)")
    said, _ = run_mod.fmu_error(e, "", "[INFO] starting\n[ERROR] stick lost\n", "joystick")
    assert said == "joystick: stick lost"
