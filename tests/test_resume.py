"""Checkpoint and resume: a resumed run is bit for bit the run that never stopped.

Two ways of stopping a run are checked: a clean stop at a checkpoint time (``run(orbits=T1)``,
then ``Simulation.resume(path).run(orbits=T)``), and SIGKILL at random moments of a
``python -m ringbox run`` subprocess followed by ``ringbox resume``. All subprocesses run with
NUMBA_NUM_THREADS=2, so every run of a comparison uses the same thread count. The helpers
(``_start``, ``_watch``, ``_signal_at``, ``_assert_whole``, ``_resume_to_the_end``,
``_assert_same_run``, ``_assert_same_checkpoint``) serve the other fault-injection tests too
(test_signals.py, test_runaway.py, test_storage_faults.py).
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from ringbox import RingConfig, Simulation, open_run

TWO_PI = 2.0 * math.pi

# Small but not trivial: gravity and collisions on, ~1,500 steps to 0.2 orbits.
SMALL = dict(n=200, lx=30.0, ly=30.0, rh_ratio=0.82, epsilon=0.5, gravity="direct",
             collisions=True, sample_every=0.016, checkpoint_every=0.05)


def _assert_same_run(run, ref):
    """Identical timeseries (every column, bit for bit) and identical final snapshot."""
    assert set(run.timeseries) == set(ref.timeseries)
    for name in ref.timeseries:
        a, b = run.timeseries[name], ref.timeseries[name]
        assert a.dtype == b.dtype and np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), \
            f"timeseries column {name} differs"
    end, ref_end = run.snapshot(-1), ref.snapshot(-1)
    assert end.t == ref_end.t
    assert np.array_equal(end.pos, ref_end.pos)
    assert np.array_equal(end.vel, ref_end.vel)
    assert np.array_equal(end.id, ref_end.id)


def _assert_same_checkpoint(run, ref):
    ck, ref_ck = run.checkpoint, ref.checkpoint
    assert ck.keys() == ref_ck.keys()
    for key, value in ref_ck.items():
        if isinstance(value, np.ndarray):
            assert np.array_equal(ck[key], value), f"checkpoint {key} differs"
        else:
            assert ck[key] == value, f"checkpoint {key} differs"


# --- 1. a clean stop at a checkpoint time ---------------------------------------------------


# the integrators, SEI's float32 gravity, direct and tree (their own kernels, so their own
# resume checks) and SEI's collision checks within a step (a candidate list built each step)
METHODS = {"hermite": dict(integrator="hermite"), "sei": dict(integrator="sei"),
           "sei-float32": dict(integrator="sei", gravity_precision="float32"),
           "sei-tree32": dict(integrator="sei", gravity="tree", gravity_precision="float32"),
           "sei-checks": dict(integrator="sei", collision_checks=4),
           "hermite-aarseth": dict(integrator="hermite", hermite_step="aarseth")}


@pytest.fixture(scope="module", params=list(METHODS))
def integrator(request):
    return METHODS[request.param]


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory, integrator):
    path = tmp_path_factory.mktemp("reference") / "full.h5"
    Simulation(RingConfig(**(SMALL | integrator), orbits=0.2)).run(output=path)
    return open_run(path)


@pytest.mark.parametrize("stops", [[0.1], [0.05, 0.15]], ids=["once", "twice"])
def test_stop_and_resume_is_bit_for_bit(tmp_path, uninterrupted, integrator, stops):
    path = tmp_path / "part.h5"
    Simulation(RingConfig(**(SMALL | integrator), orbits=stops[0])).run(output=path)
    for t_prev, t_stop in zip(stops, [*stops[1:], 0.2], strict=True):
        assert open_run(path).checkpoint["t"] == t_prev * TWO_PI
        Simulation.resume(path).run(orbits=t_stop)
    run = open_run(path)
    _assert_same_run(run, uninterrupted)
    _assert_same_checkpoint(run, uninterrupted)
    assert run.config == uninterrupted.config
    # the clean stops left their final snapshots; the run's own ones are all there too
    assert set(uninterrupted.snapshot_times) <= set(run.snapshot_times)


def test_stop_at_a_checkpoint_time_off_by_an_ulp(tmp_path):
    cfg = dict(SMALL, checkpoint_every=0.02)
    assert 3 * (0.02 * TWO_PI) != 0.06 * TWO_PI  # the case this test is about
    ref = Simulation(RingConfig(**cfg, orbits=0.1)).run(output=tmp_path / "ref.h5")
    path = tmp_path / "part.h5"
    Simulation(RingConfig(**cfg, orbits=0.06)).run(output=path)
    run = Simulation.resume(path).run(orbits=0.1)
    _assert_same_run(run, ref)


# --- 2. SIGKILL at random moments -----------------------------------------------------------
#
# A kill moment is "a random fraction of a checkpoint interval after the k-th commit the process
# makes", k random too: anchored to the run's own progress, so it lands mid-run however fast or
# loaded the machine is (a pure wall-clock delay mostly lands in start-up or the final picture
# for a run this short). Commits are seen as changes of the file's inode: each one os.replaces
# the file. The interval is the median one of an uninterrupted reference run.

KILL_ORBITS = 0.25  # checkpoints at 0, 0.05, ..., 0.25 orbits
KILL_ARGS = ["--n", "200", "--lx", "30", "--ly", "30", "--rh-ratio", "0.82", "--epsilon", "0.5",
             "--gravity", "direct", "--sample-every", "0.016", "--checkpoint-every", "0.05"]


def _env():
    env = dict(os.environ, NUMBA_NUM_THREADS="2")
    env.pop("NUMBA_DISABLE_JIT", None)
    return env


def _ringbox_cmd(*args):
    return [sys.executable, "-m", "ringbox", *args]


def _run_cmd(path, *extra):
    return _ringbox_cmd("run", *KILL_ARGS, "--orbits", str(KILL_ORBITS), "--output", str(path),
                        *extra)


def _complete(cmd):
    return subprocess.run(cmd, env=_env(), capture_output=True, text=True, timeout=600)


def _start(cmd, stderr=subprocess.DEVNULL):
    """The command as a subprocess; ``stderr=subprocess.PIPE`` keeps its stderr (text)."""
    return subprocess.Popen(cmd, env=_env(), stdout=subprocess.DEVNULL, stderr=stderr,
                            text=True)


def _version(path):
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return None
    return st.st_ino, st.st_mtime_ns


def _watch(path, proc, n_commits=None, timeout=300.0):
    """Times of the changes of the file at path while proc runs, up to n_commits of them
    (None: until proc ends). Returns (times, still_running)."""
    times, last = [], _version(path)
    deadline = time.monotonic() + timeout
    while proc.poll() is None and time.monotonic() < deadline:
        v = _version(path)
        if v != last:
            times.append(time.monotonic())
            last = v
            if n_commits is not None and len(times) >= n_commits:
                return times, True
        time.sleep(0.001)
    return times, proc.poll() is None


def _signal_at(proc, path, n_commits, delay, signum):
    """Send signum to proc ``delay`` seconds after its n_commits-th change of path (run file
    creation included); returns True if it was still running then (it is left to end)."""
    _, running = _watch(path, proc, n_commits)
    if running:
        try:
            proc.wait(timeout=delay)
        except subprocess.TimeoutExpired:
            proc.send_signal(signum)
            return True
    return False


def _kill_at(proc, path, n_commits, delay):
    """SIGKILL proc ``delay`` seconds after its n_commits-th change of path (run file creation
    included); returns True if it was still running then."""
    sent = _signal_at(proc, path, n_commits, delay, signal.SIGKILL)
    if sent:
        proc.wait()
        return True
    assert proc.wait() == 0
    return False


def _assert_whole(path):
    """The committed file is whole: it opens, its timeseries columns have one length, t
    increases, and its snapshots, rows and checkpoint tell one story (nothing after the
    checkpoint, the checkpoint's step count at least the last row's)."""
    run = open_run(path)
    ts = run.timeseries
    assert len({len(ts[name]) for name in ts}) <= 1, "timeseries columns of unequal length"
    assert np.all(np.diff(ts.t) > 0), "timeseries t does not increase"
    assert np.all(np.diff(run.snapshot_times) > 0), "snapshot times do not increase"
    ck = run.checkpoint
    assert ck is not None, "no checkpoint"
    assert ts.n_rows == 0 or ts.t[-1] <= ck["t"], "timeseries rows after the checkpoint"
    assert ts.n_rows == 0 or ts.n_steps[-1] <= ck["n_steps"]
    assert run.n_snapshots == 0 or run.snapshot_times[-1] <= ck["t"], "snapshots after it"
    n = len(ck["id"])
    assert ck["pos"].shape == ck["vel"].shape == (n, 3)
    assert np.isfinite(ck["pos"]).all() and np.isfinite(ck["vel"]).all()
    for i in (0, -1):
        snap = run.snapshot(i) if run.n_snapshots else None
        assert snap is None or snap.pos.shape == (n, 3) and np.isfinite(snap.pos).all()
    assert not path.with_name(path.name + ".tmp").exists(), "a .tmp left behind"
    return run


def _reference_run(d, args, run_cmd, n_commits):
    """An uninterrupted run of ``run_cmd`` in d, after a short run of ``args`` that fills
    numba's cache; checks it made ``n_commits`` commits and returns (the run, the median
    seconds between its commits)."""
    warm = _complete(_ringbox_cmd("run", *args, "--orbits", "0.02", "--output",
                                  str(d / "warm.h5")))
    assert warm.returncode == 0, warm.stderr
    path = d / "reference.h5"
    proc = _start(run_cmd(path))
    times, _ = _watch(path, proc)
    assert proc.wait() == 0
    assert len(times) == n_commits, times
    return open_run(path), float(np.median(np.diff(times[1:])))


@pytest.fixture(scope="module")
def kill_reference(tmp_path_factory):
    """The uninterrupted reference run; and the median seconds between its checkpoint
    commits: creation, the commit at t = 0, then one per checkpoint (0.05 ... 0.25 orbits)."""
    run, interval = _reference_run(tmp_path_factory.mktemp("kill"), KILL_ARGS, _run_cmd,
                                   2 + round(KILL_ORBITS / 0.05))
    print(f"reference: {interval * 1e3:.0f} ms between checkpoints")
    return run, interval


def _checkpoint_orbits(path):
    if not path.exists():
        return None
    ck = open_run(path).checkpoint  # the file is readable after a SIGKILL at any moment
    return None if ck is None else round(ck["t"] / TWO_PI, 9)


def _resume_to_the_end(path, run_cmd=None):
    """``ringbox resume`` to the end; a run killed before its first checkpoint starts again
    (``run_cmd(path, *extra)``: the command that starts it, by default ``_run_cmd``)."""
    r = _complete(_ringbox_cmd("resume", str(path)))
    if r.returncode == 2:
        # No file, or a file with no checkpoint yet: resume says so in one line and writes
        # nothing; the run can only start again from scratch.
        assert r.stderr.startswith("ringbox: error: ") and r.stderr.count("\n") == 1, r.stderr
        assert "does not exist" in r.stderr or "no checkpoint" in r.stderr, r.stderr
        r = _complete((run_cmd or _run_cmd)(path, "--force"))
        assert r.returncode == 0, r.stderr
        return "ran again"
    assert r.returncode == 0, r.stderr
    return "resumed"


def test_sigkill_at_random_moments_then_resume_is_bit_for_bit(tmp_path, kill_reference):
    ref, interval = kill_reference
    rng = np.random.default_rng(20240917)
    # (k, f): kill f checkpoint intervals after the process's k-th commit. The run's commits
    # are: 1 creation, 2 t = 0, 3 t = 0.05 orbits, ...; a resume's first is its first checkpoint.
    moments = list(zip(rng.integers(3, 6, 3).tolist(), rng.uniform(0, 1, 3).tolist(),
                       strict=True))
    trials = [[m] for m in moments]  # three runs killed once
    trials.append([(2, float(rng.uniform(0, 1))), (1, float(rng.uniform(0, 1)))])  # and resume
    trials.append(["early"])  # killed 0.05 s after its start, before the run file can exist
    outcomes = []
    for i, kills in enumerate(trials):
        path = tmp_path / f"killed-{i}.h5"
        left = []
        for j, moment in enumerate(kills):
            proc = _start(_run_cmd(path) if j == 0 else _ringbox_cmd("resume", str(path)))
            if moment == "early":
                time.sleep(0.05)
                proc.send_signal(signal.SIGKILL)
                proc.wait()
            else:
                k, f = moment
                assert _kill_at(proc, path, k, f * interval), "the run ended before the kill"
            left.append(_checkpoint_orbits(path))
        how = _resume_to_the_end(path)
        outcomes.append((kills, left, how))
        run = open_run(path)
        _assert_same_run(run, ref)
        _assert_same_checkpoint(run, ref)
        assert run.config == ref.config
        assert np.array_equal(run.snapshot_times, ref.snapshot_times)
        assert not path.with_name(path.name + ".tmp").exists()
    print("\n".join(f"kills {kills}: checkpoints left at {left} orbits, then {how}"
                    for kills, left, how in outcomes))
    for _, left, how in outcomes[:3]:
        # killed after the commit at 0.05 orbits or later, so there was a checkpoint to resume
        assert how == "resumed" and left[0] is not None and left[0] >= 0.05
    assert any(0 < t < KILL_ORBITS for _, left, _ in outcomes for t in left if t is not None)
    assert outcomes[-1][1] == [None] and outcomes[-1][2] == "ran again"


def test_resume_refuses_a_file_without_checkpoint(tmp_path):
    """The state a kill between the file's creation and its first commit leaves behind."""
    from ringbox.core.runfile import RunWriter

    path = tmp_path / "empty.h5"
    RunWriter.create(path, RingConfig(**SMALL).to_dict())
    before = path.read_bytes()
    r = _complete(_ringbox_cmd("resume", str(path)))
    assert r.returncode == 2
    assert r.stderr.startswith("ringbox: error: ") and "no checkpoint" in r.stderr
    assert r.stderr.count("\n") == 1
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty.h5"]


def test_resume_cli_continues_a_finished_run_bit_for_bit(tmp_path, uninterrupted, integrator):
    """``ringbox resume --orbits`` on a run that ended at a checkpoint time."""
    from click.testing import CliRunner

    from ringbox.cli import cli

    path = tmp_path / "short.h5"
    Simulation(RingConfig(**(SMALL | integrator), orbits=0.1)).run(output=path)
    result = CliRunner().invoke(cli, ["resume", str(path), "--orbits", "0.2"])
    assert result.exit_code == 0, result.output
    assert Path(path.with_suffix(".png")).exists()
    _assert_same_run(open_run(path), uninterrupted)


def test_a_finished_run_lets_its_file_go_and_the_same_sim_goes_on(tmp_path):
    """After ``run`` returns, another writer may open the file (a notebook's sim does not block
    a resume elsewhere); the sim itself continues it, the same as one longer run."""
    cfg = RingConfig(n=60, lx=20.0, ly=20.0, integrator="sei", checkpoint_every=0.02,
                     snapshot_every=0.02, sample_every=0.01)
    ref = Simulation(cfg).run(orbits=0.06, output=tmp_path / "ref.h5")
    sim = Simulation(cfg)
    sim.run(orbits=0.03, output=tmp_path / "two.h5")
    other = subprocess.run([sys.executable, "-c", "import sys; from ringbox.core.runfile import "
                            "RunWriter; RunWriter.reopen(sys.argv[1]).close()",
                            str(tmp_path / "two.h5")], capture_output=True, text=True)
    assert other.returncode == 0, other.stderr  # refused while the sim held the file
    run = sim.run(orbits=0.06)
    _assert_same_run(run, ref)
    _assert_same_checkpoint(run, ref)


def test_given_particles_and_resumed_states_pass_the_memory_check(monkeypatch, tmp_path):
    """Simulation(cfg) is checked by initial_conditions; given particles and resumed states
    are checked too, before their cell grids and step arrays are allocated."""
    import ringbox.core.memory as memory
    from ringbox.core.config import ConfigError

    cfg = RingConfig(n=60, lx=20.0, ly=20.0, integrator="sei")
    sim = Simulation(cfg)
    sim.run(orbits=0.01, output=tmp_path / "a.h5")
    monkeypatch.setattr(memory, "available_bytes", lambda: 1024)
    with pytest.raises(ConfigError, match="GiB of memory"):
        Simulation(cfg, pos=sim.pos, vel=sim.vel)
    with pytest.raises(ConfigError, match="GiB of memory"):
        Simulation.resume(tmp_path / "a.h5")


def test_a_file_from_before_a_new_column_resumes_with_it(tmp_path):
    """A run file written before a timeseries column existed (``mean_epsilon`` here) resumes:
    the column is added, NaN in the rows written before, and the rest is the run that never
    stopped."""
    import h5py

    cfg = RingConfig(n=60, lx=20.0, ly=20.0, integrator="sei", checkpoint_every=0.02,
                     snapshot_every=0.02, sample_every=0.01)
    ref = Simulation(cfg).run(orbits=0.04, output=tmp_path / "ref.h5")
    old = tmp_path / "old.h5"
    Simulation(cfg).run(orbits=0.02, output=old)
    with h5py.File(old, "r+") as f:  # as an older ringbox wrote it
        del f["timeseries/mean_epsilon"]
        del f["checkpoint"].attrs["eps_since_sample"]
    n_old = open_run(old).timeseries.n_rows
    run = Simulation.resume(old).run(orbits=0.04)
    ts, want = run.timeseries, ref.timeseries
    assert set(ts) == set(want)
    for name in want:
        if name != "mean_epsilon":
            assert np.array_equal(ts[name], want[name], equal_nan=True), name
    assert np.isnan(ts["mean_epsilon"][:n_old]).all()
    later = slice(n_old, None)
    assert np.array_equal(ts["mean_epsilon"][later], want["mean_epsilon"][later], equal_nan=True)
    assert np.array_equal(run.snapshot(-1).pos, ref.snapshot(-1).pos)
