"""The carried run file (core/carry.py): a run stopped half way, packed, and resumed from the
packed file on "another machine" (a fresh directory) is the run that never stopped, bit for bit;
the packed file is a run file; its float32 snapshots' loss is bounded by float32's rounding; a
sized run carries its /particles; the snapshot rule keeps what docs/carry.md says."""

from __future__ import annotations

import json
import math
import os

import h5py
import numpy as np
import pytest
from click.testing import CliRunner

from ringbox import RingConfig, Simulation, open_run
from ringbox.cli import cli
from ringbox.core import carry
from ringbox.core.config import ConfigError
from ringbox.core.runfile import RunFileError

TWO_PI = 2.0 * math.pi
# float32's unit roundoff: round to nearest keeps |x32 - x| <= 2^-24 |x| (24-bit significand)
U32 = 2.0**-24

# Small but not trivial (tests/test_resume.py's case): gravity and collisions on, Hermite (its
# jerk is a checkpoint array of its own), snapshots every 0.02 orbits, so a pack thins them.
SMALL = dict(n=200, lx=30.0, ly=30.0, rh_ratio=0.82, epsilon=0.5, gravity="direct",
             collisions=True, sample_every=0.016, snapshot_every=0.02, checkpoint_every=0.05)
END = 0.2  # orbits
# a sized ring (tests/test_sizes.py's): radii 4x apart, q = 3
SIZED = dict(tau=0.3, lx=30.0, ly=30.0, rh_ratio=0.82, size_distribution="power",
             size_ratio=4.0, size_index=3.0, seed=5, sample_every=0.016, snapshot_every=0.02,
             checkpoint_every=0.05)


def _names(path):
    with h5py.File(path, "r") as f:
        return {name: float(g.attrs["t"]) for name, g in f["snapshots"].items()}


def _raw_snapshot(path, name):
    with h5py.File(path, "r") as f:
        g = f["snapshots"][name]
        return g["pos"][...], g["vel"][...], g["id"][...], dict(g.attrs)


def _assert_same_timeseries(run, ref):
    assert list(run.timeseries) == list(ref.timeseries)
    for name in ref.timeseries:
        a, b = run.timeseries[name], ref.timeseries[name]
        assert a.dtype == b.dtype and np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), name


def _assert_same_checkpoint(run, ref):
    ck, ref_ck = run.checkpoint, ref.checkpoint
    assert ck.keys() == ref_ck.keys()
    for key, value in ref_ck.items():
        if isinstance(value, np.ndarray):
            assert ck[key].dtype == value.dtype and np.array_equal(ck[key], value), key
        else:
            assert type(ck[key]) is type(value) and ck[key] == value, key


def _assert_same_end(run, ref):
    end, ref_end = run.snapshot(-1), ref.snapshot(-1)
    assert end.t == ref_end.t
    for key in ("pos", "vel", "id"):
        a, b = getattr(end, key), getattr(ref_end, key)
        assert a.dtype == b.dtype and np.array_equal(a, b), key


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    path = tmp_path_factory.mktemp("reference") / "full.h5"
    Simulation(RingConfig(**SMALL, orbits=END)).run(output=path)
    return path


# --- 1. carried across machines, bit for bit --------------------------------------------------


# stops on the snapshot cadence, so that the uninterrupted run has a snapshot there too
@pytest.mark.parametrize("stops", [[0.1], [0.04, 0.14]], ids=["one-carry", "two-carries"])
def test_a_run_carried_through_the_packed_file_is_the_run_that_never_stopped(
        tmp_path, uninterrupted, stops):
    # each "machine" is a directory of its own: only the carried file goes from one to the next
    work = tmp_path / "machine0" / "run.h5"
    work.parent.mkdir()
    Simulation(RingConfig(**SMALL, orbits=stops[0])).run(output=work)
    for k, (t_stop, t_next) in enumerate(zip(stops, [*stops[1:], END], strict=True)):
        carried = tmp_path / f"carried{k}.h5"
        carry.pack(work, carried, snapshots=3, after_orbits=0.0)  # thinned: some dropped
        assert open_run(carried).checkpoint["t"] == pytest.approx(t_stop * TWO_PI, rel=1e-12)
        work = tmp_path / f"machine{k + 1}" / "run.h5"
        carry.resume(carried, work).run(orbits=t_next)
    run, ref = open_run(work), open_run(uninterrupted)
    _assert_same_timeseries(run, ref)
    _assert_same_checkpoint(run, ref)
    _assert_same_end(run, ref)
    assert run.config == ref.config
    # every snapshot made after the last carry is the uninterrupted run's, under its name;
    # the earlier ones kept are its float32 roundings, under theirs
    names, ref_names = _names(work), _names(uninterrupted)
    assert names.items() < ref_names.items()
    for name, t in names.items():
        pos, vel, ids, attrs = _raw_snapshot(work, name)
        rpos, rvel, rids, _ = _raw_snapshot(uninterrupted, name)
        assert np.array_equal(ids, rids)
        if t > stops[-1] * TWO_PI * (1 + 1e-12):
            assert pos.dtype == np.float64 and np.array_equal(pos, rpos)
            assert np.array_equal(vel, rvel)
        else:
            assert pos.dtype == np.float32 and attrs["stored_from"] == "float64"
            assert np.array_equal(pos, rpos.astype(np.float32))
            assert np.array_equal(vel, rvel.astype(np.float32))


def test_the_packed_file_is_a_run_file_with_everything_resume_needs(tmp_path, uninterrupted):
    out = tmp_path / "carried.h5"
    packed = carry.pack(uninterrupted, out)
    run, ref = open_run(out), open_run(uninterrupted)
    assert run.config == ref.config
    assert {k: v for k, v in run.attrs.items() if k != carry.CARRY_ATTR} == ref.attrs
    _assert_same_timeseries(run, ref)
    _assert_same_checkpoint(run, ref)
    assert run.particles is None and ref.particles is None
    # the checkpoint's arrays are compressed, losslessly: the same bits in fewer bytes
    with h5py.File(out, "r") as f, h5py.File(uninterrupted, "r") as g:
        assert f["checkpoint"]["pos"].compression == "gzip"
        assert f["checkpoint"]["pos"].shuffle
        for key in g["checkpoint"]:
            assert f["checkpoint"][key][...].tobytes() == g["checkpoint"][key][...].tobytes()
        ts = f["timeseries"]["t"]
        assert ts.maxshape == (None,) and ts.chunks is not None  # a resume appends to it
    assert packed.bytes == os.path.getsize(out) < os.path.getsize(uninterrupted)
    record = json.loads(run.attrs[carry.CARRY_ATTR])
    assert len(record) == 1 and record[0]["kept"] == list(packed.kept)
    assert record[0]["snapshots_in_source"] == ref.n_snapshots
    assert record[0]["checkpoint_t"] == ref.checkpoint["t"]
    # the kept snapshots carry their own times and ids
    for name, t in _names(out).items():
        assert _names(uninterrupted)[name] == t


def test_the_float32_snapshots_lose_no_more_than_float32_rounding(tmp_path, uninterrupted):
    out = tmp_path / "carried.h5"
    packed = carry.pack(uninterrupted, out, snapshots="all")
    worst = {"pos": 0.0, "vel": 0.0}
    for name in _names(uninterrupted):
        pos, vel, _, attrs = _raw_snapshot(out, name)
        rpos, rvel, _, _ = _raw_snapshot(uninterrupted, name)
        for key, stored, exact in (("pos", pos, rpos), ("vel", vel, rvel)):
            err = np.abs(stored.astype(np.float64) - exact)
            assert np.all(err <= U32 * np.abs(exact))  # round to nearest, element by element
            assert attrs[f"{key}_max_error"] == err.max()  # the loss the file states
            worst[key] = max(worst[key], err.max())
    assert worst["pos"] > 0 and worst["vel"] > 0  # it is lossy: the bound is not vacuous
    assert packed.max_error == worst
    # a box of 30 r_h: positions below 15 r_h in x, y (z far less), so errors below 15 u
    assert worst["pos"] <= U32 * 0.5 * SMALL["ly"]


def test_packing_a_carried_file_again_compounds_no_loss(tmp_path, uninterrupted):
    first, second = tmp_path / "first.h5", tmp_path / "second.h5"
    carry.pack(uninterrupted, first, snapshots="all")
    carry.pack(first, second, snapshots="all", dtype="float64")
    for name in _names(first):
        a, b = _raw_snapshot(first, name), _raw_snapshot(second, name)
        assert b[0].dtype == np.float32 and np.array_equal(a[0], b[0])
        assert np.array_equal(a[1], b[1])
        assert a[3]["pos_max_error"] == b[3]["pos_max_error"]
    assert len(json.loads(open_run(second).attrs[carry.CARRY_ATTR])) == 2


def test_float64_keeps_the_snapshots_exact(tmp_path, uninterrupted):
    out = tmp_path / "carried.h5"
    packed = carry.pack(uninterrupted, out, snapshots="all", dtype="float64")
    assert packed.max_error == {"pos": 0.0, "vel": 0.0}
    for name in _names(uninterrupted):
        a, b = _raw_snapshot(out, name), _raw_snapshot(uninterrupted, name)
        for x, y in zip(a[:3], b[:3], strict=True):
            assert x.dtype == y.dtype and np.array_equal(x, y)


def test_a_sized_run_carries_its_particles_and_resumes_bit_for_bit(tmp_path):
    ref = tmp_path / "full.h5"
    Simulation(RingConfig(**SIZED, orbits=0.1)).run(output=ref)
    work = tmp_path / "part.h5"
    Simulation(RingConfig(**SIZED, orbits=0.05)).run(output=work)
    carried = tmp_path / "carried.h5"
    carry.pack(work, carried)
    particles, ref_particles = open_run(carried).particles, open_run(ref).particles
    assert particles is not None
    for key in ("id", "radius", "mass"):
        assert particles[key].dtype == ref_particles[key].dtype
        assert np.array_equal(particles[key], ref_particles[key]), key
    with h5py.File(carried, "r") as f:
        assert f["particles"]["radius"].attrs["units"] == "r_h"
    # the kept snapshots still get their radii and masses from /particles
    snap = open_run(carried).snapshot(-1)
    assert snap.radius is not None and np.array_equal(
        snap.radius, ref_particles["radius"][ref_particles["row_of_id"][snap.id]])
    moved = tmp_path / "elsewhere" / "run.h5"
    carry.resume(carried, moved).run(orbits=0.1)
    run, full = open_run(moved), open_run(ref)
    _assert_same_timeseries(run, full)
    _assert_same_checkpoint(run, full)
    _assert_same_end(run, full)


# --- 2. the rule ------------------------------------------------------------------------------


def _cadence(indices, every=1.0):
    return np.array([i * (every * TWO_PI) for i in indices])


def test_the_rule_keeps_every_mth_cadence_time_from_the_start_and_the_last():
    # snapshots every orbit to 10 orbits, the analysis from 3: the cadence times 3..10 are
    # n = 8; K = 4 gives m = ceil(8 / 4) = 2: orbits 3, 5, 7, 9, and the last, 10
    times = _cadence(range(11))
    idx = carry.select_snapshots(times, snapshot_every=1.0, orbits=10.0, snapshots=4,
                                 t_after=3.0 * TWO_PI)
    assert list(idx) == [3, 5, 7, 9, 10]
    # half way (a file that holds orbits 0..6, its checkpoint at 6): the same grid, the last
    idx = carry.select_snapshots(times[:7], snapshot_every=1.0, orbits=10.0, snapshots=4,
                                 t_after=3.0 * TWO_PI)
    assert list(idx) == [3, 5, 6]
    # that file resumed holds 3, 5, 6 and then 7..10: packing it again keeps the same grid
    later = _cadence([3, 5, 6, 7, 8, 9, 10])
    idx = carry.select_snapshots(later, snapshot_every=1.0, orbits=10.0, snapshots=4,
                                 t_after=3.0 * TWO_PI)
    assert list(later[idx] / TWO_PI) == pytest.approx([3, 5, 7, 9, 10])
    # K at least the cadence times after the start: all of them (m = 1)
    idx = carry.select_snapshots(times, snapshot_every=1.0, orbits=10.0, snapshots=8,
                                 t_after=3.0 * TWO_PI)
    assert list(idx) == [3, 4, 5, 6, 7, 8, 9, 10]
    # no start given: from t = 0, 11 times, K = 4: m = ceil(11 / 4) = 3: 0, 3, 6, 9, and 10
    idx = carry.select_snapshots(times, snapshot_every=1.0, orbits=10.0, snapshots=4)
    assert list(idx) == [0, 3, 6, 9, 10]
    # K = 1: m = 11, the first cadence time alone, and the last
    assert list(carry.select_snapshots(times, snapshot_every=1.0, orbits=10.0,
                                       snapshots=1)) == [0, 10]


def test_the_rule_keeps_the_last_before_the_checkpoint_and_a_runaway_after_it():
    # an end off the cadence (10.5 orbits) and a runaway's snapshot after the checkpoint
    times = np.append(_cadence(range(11)), [10.5 * TWO_PI, 10.6 * TWO_PI])
    idx = carry.select_snapshots(times, snapshot_every=1.0, orbits=11.0, snapshots=2,
                                 t_after=6.0 * TWO_PI, checkpoint_t=10.5 * TWO_PI)
    # cadence times 6..11: n = 6, m = 3: 6 and 9 (the file has no 12), the last before the
    # checkpoint (10.5) and the runaway's (10.6)
    assert list(idx) == [6, 9, 11, 12]


def test_the_rule_with_all_or_given_indices():
    times = _cadence(range(6))
    assert list(carry.select_snapshots(times, snapshot_every=1.0, orbits=5.0,
                                       snapshots="all")) == list(range(6))
    assert list(carry.select_snapshots(times, snapshot_every=1.0, orbits=5.0,
                                       snapshots=[0, -3])) == [0, 3, 5]


@pytest.mark.parametrize("bad, fragment", [(0, "at least 1"), ("some", "'all'"),
                                           ([7], "index 7"), ([True], "list of snapshot"),
                                           ([1.5], "list of snapshot")])
def test_the_rule_refuses_bad_arguments(bad, fragment):
    with pytest.raises(ConfigError, match=fragment.replace("(", r"\(")):
        carry.select_snapshots(_cadence(range(6)), snapshot_every=1.0, orbits=5.0,
                               snapshots=bad)


def test_the_default_start_is_the_relaxation_time_and_after_orbits_overrides_it(
        tmp_path, uninterrupted):
    from ringbox.analysis import relaxation_time

    ts = open_run(uninterrupted).timeseries
    packed = carry.pack(uninterrupted, tmp_path / "a.h5")
    assert packed.t_after == relaxation_time(ts.t, ts.vx_rms)
    packed = carry.pack(uninterrupted, tmp_path / "b.h5", after_orbits=0.1, snapshots=2)
    # cadence 0.02 to 0.2 from 0.1: indices 5..10, n = 6, m = 3: 5 and 8, and the last, 10
    assert packed.t_after == 0.1 * TWO_PI
    assert [round(t / (0.02 * TWO_PI)) for t in packed.times] == [5, 8, 10]


# --- 3. errors and the working copy -----------------------------------------------------------


def test_pack_refuses_what_it_cannot_carry(tmp_path, uninterrupted):
    out = tmp_path / "carried.h5"
    with pytest.raises(ConfigError, match="is the run file itself"):
        carry.pack(uninterrupted, uninterrupted)
    with pytest.raises(ConfigError, match="dtype"):
        carry.pack(uninterrupted, out, dtype="float16")
    with pytest.raises(ConfigError, match="after_orbits"):
        carry.pack(uninterrupted, out, after_orbits=-1.0)
    with pytest.raises(RunFileError):
        carry.pack(tmp_path / "missing.h5", out)
    carry.pack(uninterrupted, out)
    with pytest.raises(FileExistsError):
        carry.pack(uninterrupted, out)
    carry.pack(uninterrupted, out, force=True)
    assert not out.with_name(out.name + ".tmp").exists()
    bare = tmp_path / "bare.h5"
    with h5py.File(bare, "w") as f:
        f.attrs["config"] = json.dumps(open_run(uninterrupted).config)
        for g in ("timeseries", "snapshots", "checkpoint"):
            f.create_group(g)
    with pytest.raises(ConfigError, match="no checkpoint"):
        carry.pack(bare, tmp_path / "bare-carried.h5")


def test_carried_path_mirrors_runs_and_adopt_copies_only_a_missing_file(
        tmp_path, monkeypatch, uninterrupted):
    monkeypatch.chdir(tmp_path)
    run_path = carry.RUNS_ROOT / "reproduction" / "table3" / "n2460.h5"
    assert carry.carried_path(run_path) == carry.CARRY_ROOT / "reproduction/table3/n2460.h5"
    assert carry.carried_path(tmp_path / run_path) == carry.CARRY_ROOT / \
        "reproduction/table3/n2460.h5"
    assert carry.carried_path(tmp_path / "elsewhere.h5") is None
    assert carry.adopt(run_path) == "none"
    carried = carry.carried_path(run_path)
    carried.parent.mkdir(parents=True)
    source = tmp_path / "source.h5"
    source.write_bytes(uninterrupted.read_bytes())
    source.with_suffix(".wall").write_text("0 0.2 12.5\n")
    carry.pack(source, carried)
    assert carried.with_suffix(".wall").read_text() == "0 0.2 12.5\n"
    assert carry.adopt_missing([run_path]) == [run_path]
    assert run_path.read_bytes() == carried.read_bytes()
    assert run_path.with_suffix(".wall").read_text() == "0 0.2 12.5\n"
    run_path.write_bytes(b"the working file, further along")
    assert carry.adopt(run_path) == "present"
    assert run_path.read_bytes() == b"the working file, further along"  # never replaced


# --- 4. the command ---------------------------------------------------------------------------


def _invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


def _assert_one_error_line(result, *fragments):
    assert result.exit_code == 2, result.output
    err = result.stderr
    assert err.startswith("ringbox: error: ") and err.count("\n") == 1, err
    assert err.strip().endswith("."), err
    for fragment in fragments:
        assert fragment in err, err


def test_the_pack_command(tmp_path, monkeypatch, uninterrupted):
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "carried.h5"
    result = _invoke("pack", uninterrupted, "-o", out, "--snapshots", "3", "--after", "0.1")
    assert result.exit_code == 0, result.output
    assert "checkpoint at t = 0.2 orbits, exact" in result.output
    # cadence 0.02 from 0.1 to 0.2: n = 6, K = 3, m = 2: indices 5, 7, 9, and the last, 10
    assert "4 of 11 snapshots" in result.output
    assert [round(t / (0.02 * TWO_PI)) for t in open_run(out).snapshot_times] == [5, 7, 9, 10]
    # without -o, a run under runs/ goes to its mirror under docs/carried/
    run_path = tmp_path / "runs" / "x" / "run.h5"
    run_path.parent.mkdir(parents=True)
    run_path.write_bytes(uninterrupted.read_bytes())
    result = _invoke("pack", "runs/x/run.h5", "--snapshots", "all")
    assert result.exit_code == 0, result.output
    assert open_run(tmp_path / "docs" / "carried" / "x" / "run.h5").n_snapshots == 11


@pytest.mark.parametrize("args, fragments", [
    (["missing.h5", "-o", "c.h5"], ["does not exist"]),
    (["{run}", "-o", "c.h5", "--snapshots", "0"], ["--snapshots", "'0'"]),
    (["{run}", "-o", "c.h5", "--after", "nan"], ["--after"]),
    (["{run}"], ["not under runs/", "--output"]),
    (["{run}", "-o", "{run}"], ["the run file itself"]),
    (["{run}", "-o", "exists.h5"], ["exists", "--force"]),
])
def test_the_pack_command_errors_are_one_line(tmp_path, monkeypatch, uninterrupted, args,
                                              fragments):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "exists.h5").write_bytes(b"")
    result = _invoke("pack", *[a.format(run=uninterrupted) for a in args])
    _assert_one_error_line(result, *fragments)
    assert not (tmp_path / "c.h5").exists()


def test_reproduce_copies_in_the_carried_run_files_it_lacks(tmp_path, monkeypatch):
    from ringbox.paper import experiments, reproduce

    monkeypatch.chdir(tmp_path)
    exp = experiments.get("table1", quick=True)
    out = reproduce.default_out(exp)
    first, second = reproduce.tasks(exp, out)[:2]
    # a finished short run stands in for the carried file of the first task
    src = tmp_path / "src.h5"
    Simulation(RingConfig(n=40, lx=20.0, ly=20.0, orbits=0.01)).run(output=src)
    carried = carry.carried_path(first.path)
    carried.parent.mkdir(parents=True)
    carry.pack(src, carried)
    assert reproduce.adopt_carried(exp, out) == [first.name]
    assert first.path.is_file() and not second.path.exists()
    assert open_run(first.path).timeseries.n_rows == open_run(src).timeseries.n_rows
    assert reproduce.adopt_carried(exp, out) == []  # present now: never replaced
