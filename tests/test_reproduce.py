"""ringbox reproduce: the experiments as data, the sweep on a real dask scheduler with two
workers (and with one of them SIGKILLed mid-run), the comparison's arithmetic, and the trend
checks decided on the paper's own numbers."""

from __future__ import annotations

import json
import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import ringbox
from ringbox.cli import cli
from ringbox.core import units
from ringbox.core.config import RingConfig
from ringbox.core.runfile import open_run
from ringbox.core.simulation import Simulation
from ringbox.paper import experiments as E
from ringbox.paper import reproduce as R
from ringbox.paper.experiments import Experiment, Reference, RunSpec
from ringbox.paper.reference import table
from ringbox.paper.summary import summarize
from ringbox.tools.sweep import KEY_PREFIX, status

SRC = Path(ringbox.__file__).resolve().parents[1]
PNG = b"\x89PNG\r\n\x1a\n"
PAPER_VX = Reference(1.0, 0.1)  # a made-up reference: these tests check the plumbing
# r_p = 0.61 r_h; 200 particles in a 30 x 30 box (tau 0.26): about 2.5 s per orbit on one core
TINY = dict(n=200, lx=30.0, ly=30.0, orbits=0.3, snapshot_every=0.1, checkpoint_every=0.02)
RESULT_KEYS = {"experiment", "quantity", "params", "paper", "paper_err", "paper_err_mean",
               "salo", "value", "value_err", "value_err_mean", "ratio", "within",
               "within_fluct", "quick"}


def tiny(orbits: float) -> Experiment:
    """Two runs of one config: a and b must end bit for bit alike, whatever happens to a."""
    inputs = dict(TINY, orbits=orbits)
    return Experiment("tiny", "two tiny runs", tuple(
        RunSpec(name, inputs, {"k": k}, {"vx_rms": PAPER_VX}) for k, name in enumerate("ab")),
        ("vx_rms",), "k")


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """A real `dask scheduler` and two `dask worker`s (one thread each) on 127.0.0.1."""
    from distributed import Client

    logs = tmp_path_factory.mktemp("dask-logs")
    env = dict(os.environ, NUMBA_NUM_THREADS="1",
               PYTHONPATH=os.pathsep.join(p for p in (str(SRC), os.environ.get("PYTHONPATH"))
                                          if p))
    address = f"tcp://127.0.0.1:{_free_port()}"
    procs = []

    def start(name, *args):
        log = open(logs / f"{name}.log", "w")  # noqa: SIM115 - closed with the process
        procs.append((subprocess.Popen([sys.executable, "-m", *args], env=env, stdout=log,
                                       stderr=subprocess.STDOUT), log))

    try:
        start("scheduler", "distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port",
              address.rsplit(":", 1)[1], "--no-dashboard")
        for i in range(2):
            start(f"worker{i}", "distributed.cli.dask_worker", address, "--nthreads", "1",
                  "--no-nanny", "--host", "127.0.0.1", "--no-dashboard")
        with Client(address, timeout="60s") as client:
            client.wait_for_workers(2, timeout=60)
        yield address
    finally:
        for p, _ in reversed(procs):  # the workers, then the scheduler
            if p.poll() is None:
                p.terminate()
        for p, log in procs:
            try:
                p.wait(timeout=5)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
            log.close()


def _finished_alike(out: Path, exp: Experiment) -> None:
    cfg = exp.runs[0].config
    for r in exp.runs:
        assert status(out / f"{r.name}.h5", cfg) == "finished"
    a, b = open_run(out / "a.h5"), open_run(out / "b.h5")
    assert np.all(np.diff(a.timeseries.t) > 0)
    for col in ("t", "vx_rms", "vy_rms", "vz_rms", "n_collisions"):
        np.testing.assert_array_equal(a.timeseries[col], b.timeseries[col])
    np.testing.assert_array_equal(a.snapshot(-1).pos, b.snapshot(-1).pos)
    assert a.snapshot_times[-1] == pytest.approx(cfg.orbits * units.T_ORBIT, rel=1e-9)


def test_reproduce_through_a_scheduler_makes_both_runs_and_the_report(cluster, tmp_path,
                                                                      monkeypatch):
    exp = tiny(TINY["orbits"])
    monkeypatch.setitem(E.EXPERIMENTS, "tiny", lambda: exp)
    result = invoke("reproduce", "tiny", "--scheduler", cluster, "--out", tmp_path)
    assert result.exit_code == 0, result.output
    assert "made: a, b; resumed: none" in result.stderr
    _finished_alike(tmp_path, exp)

    rows = json.loads((tmp_path / "results.json").read_text())
    assert [(r["run"], r["quantity"]) for r in rows] == [("a", "vx_rms"), ("b", "vx_rms")]
    for row in rows:
        assert RESULT_KEYS <= set(row)
        s = summarize(tmp_path / f"{row['run']}.h5")
        assert row["value"] == s["vx_rms"] and row["value_err"] == s["vx_rms_fluct"]
        assert row["ratio"] == pytest.approx(row["value"] / PAPER_VX.value)
        assert row["value_err_mean"] == s["vx_rms_err"]
        # the paper's error of the mean, assumed: its fluctuation x ringbox's err / fluct
        assert row["paper_err_mean"] == pytest.approx(
            PAPER_VX.err * s["vx_rms_err"] / s["vx_rms_fluct"])
        bound = 2.0 * math.hypot(row["paper_err_mean"], row["value_err_mean"])
        assert row["within"] == (abs(row["value"] - PAPER_VX.value) <= bound)
        fluct = math.hypot(PAPER_VX.err, row["value_err"])
        assert row["within_fluct"] == (abs(row["value"] - PAPER_VX.value) <= fluct)
        assert row["quick"] is False and row["salo"] is None
    report = (tmp_path / "report.md").read_text()
    assert "| a | k 0 | vx_rms |" in report and "| b | k 1 | vx_rms |" in report
    assert "QUICK" not in report
    for png in ("vx_rms.png", "timeseries.png"):
        assert (tmp_path / png).read_bytes()[:8] == PNG
        assert f"({png})" in report

    before = (tmp_path / "a.h5").stat().st_mtime_ns
    again = invoke("reproduce", "tiny", "--scheduler", cluster, "--out", tmp_path)
    assert again.exit_code == 0, again.output
    assert "2 already finished; made: none; resumed: none" in again.stderr
    assert (tmp_path / "a.h5").stat().st_mtime_ns == before


def test_a_worker_killed_mid_run_loses_no_run(cluster, tmp_path, monkeypatch):
    """SIGKILL the worker that runs a, mid-run: rerunning completes both, a resumed from its
    checkpoint and bit for bit the same as b. (Kills one of the module's two workers: last.)"""
    from distributed import Client

    exp = tiny(1.0)
    monkeypatch.setitem(E.EXPERIMENTS, "tiny", lambda: exp)
    first = []
    thread = threading.Thread(target=lambda: first.append(CliRunner().invoke(
        cli, ["reproduce", "tiny", "--scheduler", cluster, "--out", str(tmp_path)])))
    thread.start()
    end = exp.runs[0].config.orbits * units.T_ORBIT
    killed = None
    with Client(cluster, timeout="30s") as client:
        deadline = time.monotonic() + 90
        while killed is None and time.monotonic() < deadline:
            time.sleep(0.05)
            busy = [w for w, keys in client.processing().items()
                    if any(str(k).startswith(f"{KEY_PREFIX}-a-") for k in keys)]
            path = tmp_path / "a.h5"
            if not busy or not path.exists():
                continue
            ck = open_run(path).checkpoint
            if ck and 0.2 * end < ck["t"] < 0.8 * end:
                killed = float(ck["t"])
                pid = client.run(os.getpid, workers=busy[:1])[busy[0]]
                os.kill(pid, signal.SIGKILL)
    thread.join(timeout=120)
    assert killed is not None, "run a was never caught mid-run"
    assert not thread.is_alive()
    if first[0].exit_code == 0:  # dask gave a's task to the other worker, which resumed it
        assert "resumed: a" in first[0].stderr, first[0].output

    again = invoke("reproduce", "tiny", "--scheduler", cluster, "--out", tmp_path)
    assert again.exit_code == 0, again.output
    _finished_alike(tmp_path, exp)
    assert (tmp_path / "report.md").exists()


def test_an_existing_file_of_another_config_is_an_error(tmp_path, monkeypatch):
    exp = tiny(0.02)
    monkeypatch.setitem(E.EXPERIMENTS, "tiny", lambda: exp)
    Simulation(RingConfig(**dict(TINY, orbits=0.02, seed=7))).run(output=tmp_path / "a.h5")
    result = invoke("reproduce", "tiny", "--out", tmp_path)
    assert result.exit_code == 2
    assert result.stderr.startswith("ringbox: error: ") and "seed 7 != 1" in result.stderr
    assert not (tmp_path / "b.h5").exists()


def test_a_file_of_another_method_is_refused_and_one_without_a_newer_key_is_not(tmp_path,
                                                                               monkeypatch):
    """The method keys are pinned (dt_sei, tree_theta, gravity_precision among them): a run
    made with another integrator is refused. A stored config that lacks a key ringbox added
    later was made with that key's default, so it still matches."""
    from ringbox.tools.sweep import MismatchError, mismatches

    exp = tiny(0.02)
    monkeypatch.setitem(E.EXPERIMENTS, "tiny", lambda: exp)
    Simulation(RingConfig(**dict(TINY, orbits=0.02, integrator="sei"))).run(
        output=tmp_path / "a.h5")
    with pytest.raises(MismatchError, match="integrator 'sei' != 'hermite'"):
        status(tmp_path / "a.h5", exp.run("a").config)
    sei = E.with_method(exp, integrator="sei")
    assert status(tmp_path / "a.h5", sei.run("a").config) == "finished"
    assert "--integrator sei" in sei.command and sei.run("b").config.integrator == "sei"
    stored = RingConfig(**dict(TINY, orbits=0.02)).to_dict()
    for key in ("dt_sei", "tree_theta", "gravity_precision"):
        del stored[key]
    assert mismatches(stored, RingConfig(**dict(TINY, orbits=0.02))) == []
    assert mismatches(stored, RingConfig(**dict(TINY, orbits=0.02, tree_theta=0.3))) == [
        "tree_theta 0.5 != 0.3"]


def test_method_options_reach_every_run_and_the_default_directory():
    exp = E.get("table3", gravity="tree", integrator="sei")
    assert {(r.config.gravity, r.config.integrator) for r in exp.runs} == {("tree", "sei")}
    assert R.default_out(exp).name == "table3-tree-sei"
    assert R.default_out(E.get("table3", quick=True, gravity="tree")).name == (
        "table3-tree-hermite-quick")
    assert R.default_out(E.get("table3")).name == "table3"
    with pytest.raises(E.ConfigError, match="--gravity must be one of direct, tree"):
        E.get("table1", gravity="pm")


@pytest.mark.parametrize("args, fragment", [
    (["nosuch"], "Unknown experiment 'nosuch'; the experiments are table1, table2"),
    (["table2", "--n", "100"], "--n does not apply to table2"),
    (["table1", "--workers", "0"], "--workers must be at least 1"),
])
def test_bad_input_is_one_error_line(args, fragment, tmp_path):
    result = invoke("reproduce", *args, "--out", tmp_path / "x")
    assert result.exit_code == 2
    assert result.stderr.startswith("ringbox: error: ") and fragment in result.stderr
    assert result.stderr.count("\n") == 1
    assert not (tmp_path / "x").exists()


def test_help_says_how_to_start_a_cluster():
    text = invoke("reproduce", "--help").output
    for fragment in ("dask scheduler", "dask worker", "--nthreads 1", "dask-jobqueue",
                     "NUMBA_NUM_THREADS=1", "--scheduler"):
        assert fragment in text


# --- the experiments as data ------------------------------------------------------------------


def test_table1_runs_are_the_papers_and_their_box_matches_its_l_over_lambda_cr():
    exp = E.get("table1")
    rows = table("table1_vs_tau")
    assert [r.name for r in exp.runs] == [f"tau{row['tau']:.1f}" for row in rows]
    for r, row in zip(exp.runs, rows, strict=True):
        cfg = r.config
        assert (cfg.n, cfg.lx, cfg.ly, cfg.epsilon, cfg.rh_ratio) == (row["N"], 68.3, 68.3,
                                                                      0.5, 0.82)
        assert cfg.orbits == E.TABLE1_ORBITS[row["tau"]]
        assert cfg.tau == pytest.approx(row["tau"], abs=2e-3)
        # the paper's own L / lambda_cr column (Eq. 21) from this box and N
        assert cfg.lx / units.lambda_cr(cfg.sigma) == pytest.approx(row["L_over_lambda_cr"],
                                                                   abs=0.06)
        assert r.paper["vx_rms"].value == row["vx_rms"]
        assert r.paper["vx_rms"].salo == row["salo1995_vx_rms"]


def test_table2_eps05_is_table1_tau04_so_the_file_is_reused():
    t1 = {r.name: r for r in E.get("table1").runs}["tau0.4"].config.to_dict()
    t2 = {r.name: r for r in E.get("table2").runs}["eps0.5"].config.to_dict()
    assert t1 == t2


def test_fig4_size_is_a_parameter_that_keeps_tau():
    for n in (2460, 5052):
        exp = E.get("fig4", n=n)
        assert [r.name for r in exp.runs] == [f"tau0.3_n{n}", f"tau1.2_n{n}"]
        for r, tau in zip(exp.runs, (0.3, 1.2), strict=True):
            assert r.config.n == n and r.config.tau == pytest.approx(tau, rel=2e-3)
    paper = E.get("fig4", n=5052).runs[0].config
    assert paper.lx == pytest.approx(170.5)


@pytest.mark.parametrize("name", list(E.EXPERIMENTS))
def test_quick_keeps_every_row_with_fewer_orbits_and_particles(name):
    full, quick = E.get(name), E.get(name, quick=True)
    assert quick.quick and not full.quick and quick.command.startswith("--quick")
    assert len(quick.runs) == len(full.runs)
    for f, q in zip(full.runs, quick.runs, strict=True):
        fc, qc = f.config, q.config
        assert qc.orbits < fc.orbits and qc.n < fc.n
        assert qc.tau == pytest.approx(fc.tau, rel=3.0 / qc.n)
        assert q.paper == f.paper and q.params.keys() == f.params.keys()


# --- comparison and checks ----------------------------------------------------------------------


def test_within_judges_the_means_at_two_combined_errors():
    # errors of the means 0.03 and 0.04: combined 0.05, two of them 0.1
    assert R.compare(3.0, 0.03, 2.91, 0.04, R.WITHIN_SIGMAS)[1] is True  # 0.09 <= 0.1
    assert R.compare(3.0, 0.03, 2.89, 0.04, R.WITHIN_SIGMAS)[1] is False  # 0.11 > 0.1
    # the paper's error of the mean, assumed from ringbox's ratio for the same quantity
    assert R.paper_error_of_mean(0.4, 0.3, 0.03) == pytest.approx(0.04)
    assert R.paper_error_of_mean(None, 0.3, 0.03) is None
    assert R.paper_error_of_mean(0.4, None, 0.03) is None


def test_compare_is_the_combined_uncertainty_rule():
    assert R.compare(3.0, 0.3, 2.6, 0.4) == (pytest.approx(3.0 / 2.6), True)  # 0.4 <= 0.5
    assert R.compare(3.0, 0.3, 2.0, 0.4)[1] is False  # 1.0 > 0.5
    assert R.compare(2.5, None, 2.0, 0.5)[1] is True  # a missing error counts as 0
    assert R.compare(None, 0.1, 2.0, 0.5) == (None, None)
    assert R.compare(1.0, 0.1, None, None) == (None, None)


def _paper_summaries(exp: Experiment, key: str, err: str, rows: list[dict]) -> dict:
    out = {}
    for r, row in zip(exp.runs, rows, strict=True):
        c = r.config
        out[r.name] = {"vx_rms": row[key], "vx_rms_fluct": row[err], "n": c.n, "lx": c.lx,
                       "ly": c.ly}
    return out


def test_the_papers_own_table1_satisfies_its_stated_trends():
    exp = E.get("table1")
    s = _paper_summaries(exp, "vx_rms", "vx_err", table("table1_vs_tau"))
    assert all(c.holds for c in exp.checks(exp, s))
    s["tau0.5"] = dict(s["tau0.5"], vx_rms=2.5)  # below tau 0.4's, and Q ~ 1.2
    assert [c.holds for c in exp.checks(exp, s)] == [False, False]


def test_the_papers_own_table2_satisfies_its_stated_trends():
    exp = E.get("table2")
    s = _paper_summaries(exp, "vx_rms", "vx_err", table("table2_vs_epsilon"))
    assert all(c.holds for c in exp.checks(exp, s))
    s["eps0.3"] = dict(s["eps0.3"], vx_rms=2.0, vx_rms_fluct=0.1)  # the minimum moves to 0.3
    holds = [c.holds for c in exp.checks(exp, s)]
    assert holds[0] is False


def test_a_run_file_being_written_is_never_written_by_a_second_task(tmp_path):
    from ringbox.tools.sweep import RunBusyError, _locked, run_task

    path = tmp_path / "a.h5"
    with _locked(path), pytest.raises(RunBusyError, match="another process"):
        run_task(str(path), dict(TINY, orbits=0.02))
    assert not path.exists()
    assert run_task(str(path), dict(TINY, orbits=0.02))["status"] == "missing"  # lock released
    assert run_task(str(path), dict(TINY, orbits=0.02))["status"] == "finished"


def test_no_run_reports_the_finished_runs_and_says_which_are_missing(tmp_path, monkeypatch):
    exp = tiny(0.02)
    monkeypatch.setitem(E.EXPERIMENTS, "tiny", lambda: exp)
    empty = invoke("reproduce", "tiny", "--no-run", "--out", tmp_path)
    assert empty.exit_code == 2 and "none of the 2 run files is in" in empty.stderr
    Simulation(exp.runs[0].config).run(output=tmp_path / "a.h5")
    result = invoke("reproduce", "tiny", "--no-run", "--out", tmp_path)
    assert result.exit_code == 0, result.output
    assert not (tmp_path / "b.h5").exists()
    rows = {r["run"]: r for r in json.loads((tmp_path / "results.json").read_text())}
    assert rows["a"]["status"] == "finished" and rows["a"]["value"] is not None
    assert rows["b"]["status"] == "missing" and rows["b"]["value"] is None
    assert rows["b"]["within"] is None and rows["b"]["paper"] == PAPER_VX.value
    report = (tmp_path / "report.md").read_text()
    assert "INCOMPLETE REPORT**: 1 of 2 runs are not finished (b: missing, not measured)" in report


def test_a_shorter_run_of_the_same_inputs_is_partial_and_resumes_to_the_asked_run(tmp_path,
                                                                                   monkeypatch):
    from ringbox.tools.sweep import run_task

    exp = tiny(0.04)
    monkeypatch.setitem(E.EXPERIMENTS, "tiny", lambda: exp)
    cfg = exp.runs[0].config
    Simulation(cfg.replace(orbits=0.02)).run(output=tmp_path / "a.h5")
    assert status(tmp_path / "a.h5", cfg) == "partial"
    result = invoke("reproduce", "tiny", "--no-run", "--out", tmp_path)
    assert result.exit_code == 0, result.output
    report = (tmp_path / "report.md").read_text()
    assert "a: partial, measured up to 0.02 of 0.04 orbits; b: missing, not measured" in report
    assert run_task(str(tmp_path / "a.h5"), exp.runs[0].inputs)["status"] == "partial"
    Simulation(cfg).run(output=tmp_path / "b.h5")  # the same run, never stopped
    _finished_alike(tmp_path, exp)
    # the call's wall time is recorded with the orbits it made: 0.02 -> 0.04
    start, end, seconds = map(float, (tmp_path / "a.wall").read_text().split())
    assert (start, end) == (pytest.approx(0.02), 0.04) and seconds >= 0
    from ringbox.tools.sweep import wall_record
    assert wall_record(tmp_path / "a.h5") == (seconds, pytest.approx(0.02))
    (tmp_path / "a.wall").write_text("0.04 12.5\n")  # an older file's line: orbits unknown
    assert wall_record(tmp_path / "a.h5") == (12.5, None)
    with pytest.raises(E.ConfigError, match="orbits 0.04 != 0.02"):  # a longer file: no
        status(tmp_path / "a.h5", cfg.replace(orbits=0.02))


_LATE_ENV = """
import os, sys
import numba                      # imported before the environment says one thread
os.environ["NUMBA_NUM_THREADS"] = "1"   # what dask's nanny does, later
if sys.argv[1] == "fix":
    from ringbox.tools.sweep import one_numba_thread
    one_numba_thread()
else:
    numba.set_num_threads(1)
try:
    numba.njit(lambda x: x + 1)(1)  # any compilation re-reads the environment
    print("compiled")
except RuntimeError as e:
    print("failed:", e)
"""


def test_a_worker_whose_environment_changed_after_numba_still_compiles(tmp_path):
    """A dask worker imports numba (spawn re-imports the main script) before the nanny sets
    NUMBA_NUM_THREADS=1: numba's pool has os.cpu_count() threads, and every later compilation
    raised "Cannot set NUMBA_NUM_THREADS", failing every task after a source change. The task's
    ``one_numba_thread`` keeps the two consistent; without it the same script fails."""
    import numba

    if numba.config.NUMBA_NUM_THREADS == 1:
        pytest.skip("numba defaults to 1 thread here, so the late NUMBA_NUM_THREADS=1 matches "
                    "the pool and the failure cannot occur")
    script = tmp_path / "late_env.py"
    script.write_text(_LATE_ENV)
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_NUM_THREADS"}

    def run(mode):
        return subprocess.run([sys.executable, str(script), mode], capture_output=True,
                              text=True, env=env, timeout=120).stdout.strip()

    assert run("plain").startswith("failed: Cannot set NUMBA_NUM_THREADS")
    assert run("fix") == "compiled"


def test_tasks_go_out_costliest_first_one_per_free_thread(monkeypatch):
    """sweep hands tasks to the cluster in order of cost (N^2 x orbits), never more than its
    worker threads at once: submitted all at once, dask queued runs behind the longest one on
    the same worker while another idled. A stand-in client with one thread; the futures finish
    one poll after they are submitted."""
    from ringbox.tools import sweep as S

    monkeypatch.setattr(S, "POLL_S", 0.0)
    in_flight, order, peak = [], [], [0]

    class Future:
        def __init__(self, name):
            self.key, self.polls = name, 0

        def done(self):
            self.polls += 1
            return self.polls > 1

        def result(self):
            in_flight.remove(self.key)
            return {"status": "missing", "wall_s": 0.0}

    class Client:
        def nthreads(self):
            return {"w": 1}

        def processing(self):
            return {"w": list(in_flight)}

    def submit(task):
        order.append(task.name)
        in_flight.append(task.name)
        peak[0] = max(peak[0], len(in_flight))
        return Future(task.name)

    tasks = [S.Task(name, Path(f"/nonexistent/{name}.h5"), dict(TINY, n=n, orbits=orbits))
             for name, n, orbits in (("small", 100, 1.0), ("big", 400, 1.0),
                                     ("long", 200, 5.0), ("mid", 200, 1.0))]
    queue = sorted(tasks, key=S._cost_rank, reverse=True)
    results: dict = {}
    assert S._wait(Client(), queue, submit, results, 0, False) == {}
    assert order == ["long", "big", "mid", "small"]  # 2e5, 1.6e5, 4e4, 1e4
    assert peak[0] == 1 and set(results) == {t.name for t in tasks}


def test_table3_runs_at_tau_1_2_exactly_for_30_orbits_averaged_after_5():
    exp = E.get("table3")
    for r in exp.runs:
        cfg = r.config
        assert cfg.tau == pytest.approx(1.2, rel=1e-12) and cfg.orbits == 30.0
        if r.params["lx"] == r.params["ly"]:
            assert cfg.lx == cfg.ly
        else:
            assert cfg.ly == r.params["ly"] and abs(cfg.lx / r.params["lx"] - 1) < 0.03
    assert exp.t_min_orbits is None and exp.t_min_floor_orbits == 5.0


def test_the_averages_start_no_earlier_than_the_floor():
    from types import SimpleNamespace

    import numpy as np

    from ringbox.core.units import T_ORBIT
    from ringbox.paper.summary import equilibrium_start

    t = np.linspace(0, 10 * T_ORBIT, 626)
    vx = 2.0 + 0.01 * np.sin(40 * t)  # stationary from the start: MSER truncates early
    run = SimpleNamespace(timeseries=SimpleNamespace(t=t, vx_rms=vx, n_rows=len(t)),
                          snapshot_times=np.array([]), n_snapshots=0)
    early = equilibrium_start(run)
    assert early < 1.0 * T_ORBIT
    assert equilibrium_start(run, floor_orbits=5.0) == pytest.approx(5.0 * T_ORBIT)
    # a run shorter than the floor is averaged from its relaxation, not from after its end
    assert equilibrium_start(run, floor_orbits=12.0) == early
    # a fixed start wins over both
    assert equilibrium_start(run, 2.0, floor_orbits=5.0) == pytest.approx(2.0 * T_ORBIT)


def test_table4_tau12_is_table3s_n42780_run_and_the_small_rows_are_seed_ensembles():
    t3, t4 = E.get("table3"), E.get("table4")
    assert t4.run("tau1.2").inputs == t3.run("n42780").inputs
    assert t4.run("tau1.2").seeds == 1
    assert [t4.run(k).seeds for k in ("tau0.3", "tau0.6")] == [4, 4]
    assert t4.t_min_orbits is None and t4.t_min_floor_orbits == E.STRUCTURED_SETTLING_ORBITS
    fig4 = E.get("fig4", n=5052)
    assert {r.params["tau"]: r.config.orbits for r in fig4.runs} == E.FIG4_ORBITS
    assert [r.seeds for r in fig4.runs] == [4, 4]


def test_table4_checks_the_pitch_angle_of_the_wakes():
    exp = E.get("table4")
    wake = {"lambda_ob": 40.0, "lambda_cr": 41.0, "lambda_un": 90.0}
    summaries = {"tau0.3": {"lambda_ob": None}, "tau0.6": dict(wake, pitch_angle_deg=20.0),
                 "tau1.2": dict(wake, pitch_angle_deg=2.0)}
    checks = {c.statement.split(":")[0] + (" pitch" if "pitch" in c.statement else ""): c.holds
              for c in exp.checks(exp, summaries)}
    assert checks == {"tau0.3": True, "tau0.6": True, "tau0.6 pitch": True, "tau1.2": True,
                      "tau1.2 pitch": False}
    summaries["tau0.6"]["pitch_angle_deg"] = None
    undecided = [c for c in exp.checks(exp, summaries) if c.holds is None]
    assert [c.statement.split(":")[0] for c in undecided] == ["tau0.6"]
