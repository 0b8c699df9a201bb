import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from ringbox.core.runfile import RunWriter, Snapshot, default_output_path, open_run

CONFIG = {"tau": 0.4, "epsilon": 0.5, "lx": 68.3, "seed": 1, "gravity": "direct"}


def _particles(n, seed):
    rng = np.random.default_rng(seed)
    return rng.normal(size=(n, 3)), rng.normal(size=(n, 3)), rng.permutation(n).astype(np.int64)


def _row(t):
    return {"t": t, "vx_rms": 1.0 + t / 3, "n_collisions": int(10 * t), "converged": t > 1}


def test_round_trip_is_bit_exact(tmp_path):
    path = tmp_path / "run.h5"
    w = RunWriter.create(path, CONFIG, extra_attrs={"note": "test"})
    rows = [_row(k / 3) for k in range(5)]  # values with no short decimal form
    for row in rows:
        w.append_sample(row)
    pos, vel, ids = _particles(50, 0)
    w.add_snapshot(0.25, pos, vel, ids)
    pos_written = pos.copy()
    pos += 1.0  # the writer must have copied the arrays
    state = np.random.default_rng(3).bit_generator.state
    w.commit({"pos": pos_written, "step": 7, "t": 0.4, "integrator": "hermite", "ok": True,
              "rng": state, "dt": np.float64(1e-3)})

    run = open_run(path)
    assert run.config == CONFIG
    assert run.attrs["note"] == "test"
    for key in ("ringbox_version", "numpy_version", "numba_version", "h5py_version", "threads",
                "start_time", "hostname", "python_version"):
        assert key in run.attrs
    series = run.timeseries
    assert list(series) == ["t", "vx_rms", "n_collisions", "converged"]
    assert len(series) == 4 and series.n_rows == 5
    for name in series:
        expected = np.array([r[name] for r in rows])
        assert series[name].dtype == expected.dtype
        assert np.array_equal(series[name], expected)
    assert series.vx_rms is series["vx_rms"]

    assert run.n_snapshots == 1
    snap = run.snapshot(-1)
    assert isinstance(snap, Snapshot) and snap.t == 0.25
    assert snap.pos.dtype == np.float64 and snap.id.dtype == np.int64
    assert np.array_equal(snap.pos, pos_written) and np.array_equal(snap.vel, vel)
    assert np.array_equal(snap.id, ids)

    ck = run.checkpoint
    assert np.array_equal(ck.pop("pos"), pos_written)
    assert ck == {"step": 7, "t": 0.4, "integrator": "hermite", "ok": True, "rng": state,
                  "dt": 1e-3}


def test_create_refuses_existing_file_unless_forced(tmp_path):
    path = tmp_path / "run.h5"
    RunWriter.create(path, CONFIG)
    # in Python the way out is force=True, not the CLI's --force (issue 16)
    with pytest.raises(FileExistsError, match="force=True") as err:
        RunWriter.create(path, {"other": 1})
    assert "--force" not in str(err.value)
    assert str(path) in str(err.value)
    assert open_run(path).config == CONFIG
    RunWriter.create(path, {"other": 1}, force=True)
    assert open_run(path).config == {"other": 1}


def test_new_run_has_no_data_and_no_checkpoint(tmp_path):
    run = open_run(RunWriter.create(tmp_path / "run.h5", CONFIG).path)
    assert len(run.timeseries) == 0 and run.n_snapshots == 0 and run.checkpoint is None
    assert run.snapshot_times.shape == (0,)


def test_commits_accumulate_in_order_across_reopen(tmp_path):
    path = tmp_path / "run.h5"
    w = RunWriter.create(path, CONFIG)
    ids_by_t = {}
    for k in range(6):
        if k == 3:
            w = RunWriter.reopen(path)
        for j in range(4):
            w.append_sample(_row(k + j / 4))
        _, _, ids = _particles(10, k)
        ids_by_t[float(k)] = ids
        w.add_snapshot(k, np.zeros((10, 3)), np.zeros((10, 3)), ids)
        w.commit({"k": k})
    run = open_run(path)
    assert np.array_equal(run.timeseries.t, [k + j / 4 for k in range(6) for j in range(4)])
    assert np.array_equal(run.snapshot_times, np.arange(6.0))
    assert [np.array_equal(s.id, ids_by_t[s.t]) for s in run.iter_snapshots()] == [True] * 6
    assert run.checkpoint == {"k": 5}


def test_rows_must_keep_columns_and_kinds(tmp_path):
    w = RunWriter.create(tmp_path / "run.h5", CONFIG)
    w.append_sample({"t": 0.0, "n_collisions": 0})
    with pytest.raises(ValueError, match="columns"):
        w.append_sample({"t": 1.0})
    with pytest.raises(TypeError, match="n_collisions"):
        w.append_sample({"t": 1.0, "n_collisions": 0.5})


def test_drop_after_removes_exactly_the_later_rows_and_snapshots(tmp_path):
    path = tmp_path / "run.h5"
    w = RunWriter.create(path, CONFIG)
    for k in range(10):
        w.append_sample(_row(0.5 * k))
        w.add_snapshot(0.5 * k, np.full((3, 3), k), np.zeros((3, 3)), np.arange(3))
    w.commit({"t": 4.5})

    w = RunWriter.reopen(path)
    w.drop_after(2.0)
    w.append_sample(_row(2.25))
    w.add_snapshot(2.25, np.zeros((3, 3)), np.zeros((3, 3)), np.arange(3))
    w.commit({"t": 2.25})
    run = open_run(path)
    assert np.array_equal(run.timeseries.t, [0.0, 0.5, 1.0, 1.5, 2.0, 2.25])
    assert all(len(col) == 6 for col in run.timeseries.values())
    assert np.array_equal(run.snapshot_times, [0.0, 0.5, 1.0, 1.5, 2.0, 2.25])
    assert [s.pos[0, 0] for s in run.iter_snapshots()][:5] == [0, 1, 2, 3, 4]


def test_checkpoint_is_replaced_and_none_keeps_it(tmp_path):
    path = tmp_path / "run.h5"
    w = RunWriter.create(path, CONFIG)
    w.commit({"pos": np.ones((4, 3)), "old": 1, "t": 1.0})
    w.commit({"vel": np.zeros(4), "t": 2.0})
    ck = open_run(path).checkpoint
    assert set(ck) == {"vel", "t"} and ck["t"] == 2.0
    w.append_sample(_row(3.0))
    w.commit()
    run = open_run(path)
    assert run.timeseries.n_rows == 1 and run.checkpoint["t"] == 2.0


def test_repeated_commits_do_not_grow_the_file(tmp_path):
    path = tmp_path / "run.h5"
    w = RunWriter.create(path, CONFIG)
    sizes = []
    for k in range(40):
        w.commit({"pos": np.full((5000, 3), float(k)), "t": float(k)})
        sizes.append(os.path.getsize(path))
    assert sizes[-1] <= sizes[1] + 4096


def test_default_output_path_never_collides(tmp_path):
    first = default_output_path(tmp_path)
    assert first.parent == tmp_path and first.suffix == ".h5" and first.name.startswith("ringbox-")
    RunWriter.create(first, CONFIG)
    second = default_output_path(tmp_path)
    assert second != first and not second.exists()
    RunWriter.create(second, CONFIG)
    third = default_output_path(tmp_path, prefix="x")
    assert third.name.startswith("x-") and third not in (first, second)


# The writer loop for the kill test: each commit records the row and snapshot counts it holds.
_KILL_LOOP = """
import sys, numpy as np
from ringbox.core.runfile import RunWriter, open_run
path = sys.argv[1]
run = open_run(path)
n_rows, n_snaps = run.timeseries.n_rows, run.n_snapshots
w = RunWriter.reopen(path)
rng = np.random.default_rng(n_rows)
print("ready", flush=True)
for k in range(200):
    for j in range(3):
        w.append_sample({"t": float(n_rows), "vx_rms": rng.random()})
        n_rows += 1
    w.add_snapshot(float(n_rows), rng.random((2000, 3)), rng.random((2000, 3)), np.arange(2000))
    n_snaps += 1
    w.commit({"n_rows": n_rows, "n_snapshots": n_snaps, "pos": rng.random((2000, 3))})
"""


def test_file_survives_sigkill_at_any_moment(tmp_path):
    path = tmp_path / "run.h5"
    RunWriter.create(path, CONFIG).commit({"n_rows": 0, "n_snapshots": 0})
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    delays = np.random.default_rng().uniform(0.05, 0.8, size=5)
    previous_rows = 0
    for delay in delays:
        proc = subprocess.Popen([sys.executable, "-c", _KILL_LOOP, str(path)],
                                stdout=subprocess.PIPE, env=env)
        assert proc.stdout.readline().strip() == b"ready"
        time.sleep(delay)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        proc.stdout.close()

        run = open_run(path)
        lengths = {len(col) for col in run.timeseries.values()}
        assert len(lengths) == 1, f"unequal timeseries columns after a kill at {delay:.2f} s"
        n_rows = lengths.pop()
        assert run.checkpoint["n_rows"] == n_rows
        assert run.checkpoint["n_snapshots"] == run.n_snapshots
        assert np.array_equal(run.timeseries.t, np.arange(n_rows))
        if run.n_snapshots:
            assert run.snapshot(-1).pos.shape == (2000, 3)
        assert n_rows >= previous_rows
        previous_rows = n_rows
    assert previous_rows > 0, "no commit finished before the kills: the test proved nothing"
