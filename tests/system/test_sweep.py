"""`wallmo sweep`: cases on a Dask LocalCluster of worker processes, failures kept, one table."""
import os
import subprocess
import sys

import pytest

import wallmo
from wallmo.analysis import summary
from wallmo.control.controller import STRATEGY_IDS
from wallmo.robot.params import PAYLOAD_RANGE
from wallmo.system.studies import sweep

pytest.importorskip("dask.distributed")


def test_grid_and_seeded_sample():
    g = sweep.grid(["lift", "slide"], ["nominal", "paper"], [40.0, 130.0], [1e-3, 2e-3])
    assert len(g) == 16 and [c.index for c in g] == list(range(16))
    assert {(c.scenario, c.strategy, c.payload, c.step) for c in g} == {
        (sc, st, m, h) for sc in ("lift", "slide") for st in ("nominal", "paper")
        for m in (40.0, 130.0) for h in (1e-3, 2e-3)}
    a = sweep.sample(50, ["lift", "move"], ["nominal", "paper"], [1e-3, 5e-4], seed=3)
    assert a == sweep.sample(50, ["lift", "move"], ["nominal", "paper"], [1e-3, 5e-4], seed=3)
    assert a != sweep.sample(50, ["lift", "move"], ["nominal", "paper"], [1e-3, 5e-4], seed=4)
    assert all(PAYLOAD_RANGE[0] <= c.payload <= PAYLOAD_RANGE[1] for c in a)
    assert {c.scenario for c in a} == {"lift", "move"} and {c.step for c in a} == {1e-3, 5e-4}
    assert sweep.even_payloads(4) == [40.0, 70.0, 100.0, 130.0]


def test_small_sweep_on_a_local_cluster(built, tmp_path):
    strategies = list(STRATEGY_IDS)
    cases = sweep.grid(["lift"], strategies, [40.0, 130.0], [1e-3])
    # the plant refuses an internal step above 2 ms
    cases.append(sweep.SweepCase(len(cases), "lift", "paper", 90.0, 5e-3, h_int=5e-3))
    client = sweep.local_client(2)
    try:
        rows = sweep.run_sweep(cases, built["ssp"], client, progress=False)
        # a second sweep on the same client (its SSP upload must not release the first's)
        again = sweep.run_sweep(cases[:1], built["ssp"], client, progress=False)
    finally:
        sweep.close_client(client)
    assert again[0]["status"] == "ok" and again[0]["max_path_error_mm"] == rows[0]["max_path_error_mm"]
    assert [r["index"] for r in rows] == [c.index for c in cases]
    assert all(r["master"] == "fmpy" for r in rows)
    bad = rows[-1]
    assert bad["status"] == "failed" and "h_int" in bad["error"] and "0.005" in bad["error"]
    for case, row in zip(cases[:-1], rows[:-1]):
        assert row["status"] == "ok", row["error"]
        # each case ran its FMUs in a worker process, not here
        assert int(row["worker"].rsplit(":", 1)[1]) != os.getpid()
        ref = summary(wallmo.simulate("lift", case.strategy, payload=case.payload))
        assert row["max_path_error_mm"] == pytest.approx(ref["max_path_error_mm"], rel=1e-6)
        assert row["lift_time_0.3m_s"] > 0 and row["wall_s"] > 0
    by = {(r["strategy"], r["payload"]): r for r in rows[:-1]}
    # the payload reaches the plant: at 130 kg the nominal Lift saturates and leaves the path, at 40 kg not
    assert by[("nominal", 130.0)]["time_at_limit_1_s"] > 0 == by[("nominal", 40.0)]["time_at_limit_1_s"]
    assert by[("nominal", 130.0)]["max_path_error_mm"] > 10 * by[("nominal", 40.0)]["max_path_error_mm"]
    written = sweep.write_table(rows, tmp_path / "sweep.csv")
    back = sweep.read_table(written[0])
    assert [r["status"] for r in back] == [r["status"] for r in rows]
    assert back[0]["max_path_error_mm"] == pytest.approx(rows[0]["max_path_error_mm"], rel=1e-12)
    png = sweep.plot_summary(rows, tmp_path / "sweep.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def wallmo_cli(*args, env=None):
    return subprocess.run([sys.executable, "-m", "wallmo", *args], capture_output=True, text=True,
                          timeout=300, env={**os.environ, **(env or {})})


def test_sweep_command_writes_the_table_and_plot(built, tmp_path):
    """A failed case is a row, the table and plot are written, and the exit status says a case
    failed (so CI notices), with one line on stderr."""
    p = wallmo_cli("sweep", "--ssp", str(built["ssp"]), "--out", str(tmp_path), "--workers", "1",
                   "--strategy", "nominal", "--payload", "60", "200", "--step", "1e-3")
    assert p.returncode == 1, p.stderr
    assert "1 ok, 1 failed" in p.stdout and "payload = 200.0 kg is outside" in p.stdout
    rows = sweep.read_table(tmp_path / "sweep.csv")
    assert [(r["payload"], r["step"], r["status"]) for r in rows] == [(60.0, 1e-3, "ok"), (200.0, 1e-3, "failed")]
    assert (tmp_path / "sweep.png").is_file()
    assert "Traceback" not in p.stderr
    assert p.stderr.strip().splitlines() == [f"wallmo: error: 1 of 2 cases failed (see {tmp_path / 'sweep.csv'})"]


def test_sweep_exits_non_zero_when_every_case_failed(built, tmp_path):
    p = wallmo_cli("sweep", "--ssp", str(built["ssp"]), "--out", str(tmp_path), "--workers", "1",
                   "--strategy", "paper", "--payload", "200", "300")
    assert p.returncode == 1 and "0 ok, 2 failed" in p.stdout, (p.stdout, p.stderr)
    assert (tmp_path / "sweep.csv").is_file() and (tmp_path / "sweep.png").is_file()
    assert len(p.stderr.strip().splitlines()) == 1 and "Traceback" not in p.stderr


def test_sweep_command_unreachable_scheduler_is_one_line(built, tmp_path):
    p = wallmo_cli("sweep", "--ssp", str(built["ssp"]), "--out", str(tmp_path), "--scheduler",
                   "tcp://127.0.0.1:9", env={"DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT": "1s"})
    assert p.returncode == 1
    assert p.stderr.startswith("wallmo: error: cannot reach the dask scheduler tcp://127.0.0.1:9")
    assert len(p.stderr.strip().splitlines()) == 1


def test_sweep_command_on_an_existing_cluster(built, tmp_path):
    """--scheduler ADDRESS: the cases run on a cluster someone else started (and keeps)."""
    client = sweep.local_client(1)
    try:
        address = client.scheduler.address
        worker_pids = set(client.run(os.getpid).values())
        p = wallmo_cli("sweep", "--ssp", str(built["ssp"]), "--out", str(tmp_path), "--scheduler", address,
                       "--strategy", "paper", "--payload", "40", "130")
        assert p.returncode == 0, p.stderr
        assert f"2 cases on {address}" in p.stdout and "2 ok, 0 failed" in p.stdout
        rows = sweep.read_table(tmp_path / "sweep.csv")
        assert {int(r["worker"].rsplit(":", 1)[1]) for r in rows} <= worker_pids
        assert len(client.scheduler_info()["workers"]) == 1     # the cluster is still up
    finally:
        sweep.close_client(client)


def test_parquet_table_has_typed_columns(tmp_path):
    """With pyarrow, the table is also Parquet: numbers as float64, text as strings, missing as null."""
    pq = pytest.importorskip("pyarrow.parquet")
    rows = [{"index": 0, "scenario": "lift", "strategy": "paper", "payload": 40.0, "step": 1e-3, "h_int": None,
             "status": "ok", "error": "", "wall_s": 0.3, "worker": "h:1", "max_path_error_mm": 1.5,
             "targets_hit": True},
            {"index": 1, "scenario": "lift", "strategy": "paper", "payload": 90.0, "step": 5e-3, "h_int": None,
             "status": "failed", "error": "RunError: h_int", "wall_s": float("nan"), "worker": "h:2"}]
    written = sweep.write_table(rows, tmp_path / "sweep.csv")
    assert [p.suffix for p in written] == [".csv", ".parquet"]
    t = pq.read_table(written[1]).to_pydict()
    assert t["max_path_error_mm"] == [1.5, None] and t["error"] == ["", "RunError: h_int"]
    assert t["wall_s"] == [0.3, None] and t["targets_hit"] == [True, None] and t["h_int"] == [None, None]


def test_sweep_progress_bar_starts_at_zero_on_a_terminal(built, tmp_path):
    from tests.system.test_cli_outputs import on_terminal

    status, text = on_terminal([sys.executable, "-m", "wallmo", "sweep", "--ssp", str(built["ssp"]),
                                "--out", str(tmp_path), "--workers", "1", "--strategy", "nominal",
                                "--payload", "60", "90"])
    assert status == 0, text
    assert "sweep:   0%" in text and "0/2" in text and "2/2" in text, text
    piped = wallmo_cli("sweep", "--ssp", str(built["ssp"]), "--out", str(tmp_path), "--workers", "1",
                       "--strategy", "nominal", "--payload", "60")
    assert piped.returncode == 0 and piped.stderr == "", piped.stderr


def test_ctrl_c_ends_a_sweep_cleanly(built, tmp_path):
    """Ctrl-C on a terminal signals the whole process group, the worker processes too: one line,
    status 130, no traceback of a worker, no leaked semaphore.  The signal comes once the sweep
    says its cases are on the cluster (90 cases: minutes of work, so it is still running)."""
    import signal

    p = subprocess.Popen([sys.executable, "-m", "wallmo", "sweep", "--ssp", str(built["ssp"]),
                          "--out", str(tmp_path), "--workers", "2", "--payloads", "30"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    assert p.stdout.readline().startswith("sweep: 90 cases")     # the cluster is up, the cases sent
    os.killpg(p.pid, signal.SIGINT)
    stdout, stderr = p.communicate(timeout=300)
    assert p.returncode == 130, (stdout, stderr)
    assert stderr == "wallmo: interrupted\n", stderr
    assert not (tmp_path / "sweep.csv").exists()


@pytest.mark.parametrize("phase", ["sweep-start", "sweep-scatter"])
def test_ctrl_c_while_the_sweep_starts(built, tmp_path, phase):
    """SIGINT while the LocalCluster starts (its workers must not see it), and while the SSP goes
    to the workers: the workers are ended, one line, status 130."""
    from tests.system.test_cli_errors import interrupted_at

    interrupted_at(phase, tmp_path, "sweep", "--ssp", str(built["ssp"]), "--out", str(tmp_path),
                   "--workers", "2", "--payloads", "2", "--strategy", "nominal")
    assert not (tmp_path / "sweep.csv").exists()
