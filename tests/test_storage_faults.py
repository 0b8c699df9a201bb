"""Storage faults: output paths, damaged run files, a full disk, two writers, the picture.

Each fault is followed by the checks of tests/test_resume.py: the committed file is whole
(``_assert_whole``) and resuming it gives the run that never stopped, bit for bit
(``_assert_same_run``, ``_assert_same_checkpoint``). A full disk is both injected (an
OSError(ENOSPC) at each write of a commit, one at a time) and real (a 2 MiB tmpfs, where this
machine lets the tests mount one); two writers are two real processes.
"""

from __future__ import annotations

import errno
import json
import math
import os
import shutil
import signal
import subprocess
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
from click.testing import CliRunner
from test_resume import (
    _assert_same_checkpoint,
    _assert_same_run,
    _assert_whole,
    _complete,
    _ringbox_cmd,
    _start,
)

from ringbox import RingConfig, Simulation, open_run
from ringbox.cli import cli
from ringbox.core import durable, runfile
from ringbox.core.config import ConfigError
from ringbox.core.runfile import RunWriter

TWO_PI = 2.0 * math.pi
# SEI with direct gravity and collisions: ~100 steps to 0.1 orbit, a commit every 0.02.
FAST = dict(n=100, lx=25.0, ly=25.0, rh_ratio=0.82, epsilon=0.5, integrator="sei",
            sample_every=0.016, snapshot_every=0.02, checkpoint_every=0.02, orbits=0.1)
TINY = ["--n", "30", "--lx", "20", "--ly", "20", "--orbits", "0.02", "--integrator", "sei"]


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


def _assert_one_error_line(result, *fragments, status=2):
    assert result.exit_code == status, (result.exit_code, result.output)
    err = result.stderr
    assert err.startswith("ringbox: error: ") and err.count("\n") == 1, err
    assert err.strip().endswith("."), err
    for fragment in fragments:
        assert fragment in err, err


def _listing(directory):
    return sorted(p.name for p in Path(directory).iterdir())


def _lock_of(path):
    return path.with_name(path.name + ".writer.lock")


def _committed_whole(path):
    """tests/test_resume.py's whole-file check, plus: every snapshot holds the checkpoint's
    particles, and no commit's temporary or lock is left."""
    run = _assert_whole(path)
    ids = np.sort(run.checkpoint["id"])
    for snap in run.iter_snapshots():
        assert np.array_equal(np.sort(snap.id), ids), "a snapshot of other particles"
    assert not _lock_of(path).exists(), "a lock file left behind"
    return run


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The run of FAST that never stopped."""
    path = tmp_path_factory.mktemp("reference") / "ref.h5"
    Simulation(RingConfig(**FAST)).run(output=path)
    return open_run(path)


@pytest.fixture
def in_tmp(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    return tmp_path


@pytest.fixture
def no_simulation(monkeypatch):
    """Any Simulation built fails the test: the checks must come before any work."""
    import ringbox.core.simulation as simulation

    def refuse(*args, **kwargs):
        raise AssertionError("a Simulation was built before the output was checked")

    monkeypatch.setattr(simulation.Simulation, "__init__", refuse)
    monkeypatch.setattr(simulation.Simulation, "resume", refuse)


# --- 1. output paths: one sentence, exit 2, nothing written, before the run starts ----------


@pytest.mark.parametrize("make, output, fragment", [
    (None, "/proc/x.h5", "/proc"),
    (None, "a" * 300 + ".h5", "too long"),
    (None, "b" * 252 + ".h5", "too long"),  # fits, but its .lock and .tmp do not
    (lambda d: (d / "x.h5.tmp").mkdir(), "x.h5", "x.h5.tmp"),
    (lambda d: (d / "x.h5.writer.lock").mkdir(), "x.h5", "x.h5.writer.lock"),
    (lambda d: (d / "x.png").mkdir(), "x.h5", "x.png"),
    (lambda d: (d / "x.png").write_text("mine"), "x.h5", "x.png"),  # case 6: not replaced
    (None, "/dev/null", "not a regular file"),
], ids=["proc", "300-chars", "252-chars", "tmp-dir", "lock-dir", "png-dir", "png-exists",
        "dev-null"])
def test_run_refuses_an_output_it_cannot_write(in_tmp, no_simulation, make, output, fragment):
    if make is not None:
        make(in_tmp)
    before = _listing(in_tmp)
    force = ["--force"] if output == "/dev/null" else []
    _assert_one_error_line(invoke("run", *TINY, "-o", output, *force), fragment)
    assert _listing(in_tmp) == before
    if output == "x.h5" and (in_tmp / "x.png").is_file():
        assert (in_tmp / "x.png").read_text() == "mine"


def test_an_existing_picture_is_replaced_with_force(in_tmp):
    (in_tmp / "x.png").write_text("mine")
    result = invoke("run", *TINY, "-o", "x.h5", "--force")
    assert result.exit_code == 0, result.output
    assert (in_tmp / "x.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0,
                    reason="root writes into a read-only directory (see the tmpfs test)")
def test_run_refuses_a_read_only_directory(tmp_path, no_simulation):
    d = tmp_path / "ro"
    d.mkdir()
    d.chmod(0o555)
    try:
        _assert_one_error_line(invoke("run", *TINY, "-o", d / "x.h5"), "permission")
        assert _listing(d) == []
    finally:
        d.chmod(0o755)


def _mount_tmpfs(path: Path, options: str) -> None:
    """Mount a tmpfs at path, or skip the test where this machine does not allow it."""
    path.mkdir(exist_ok=True)
    if os.name != "posix" or os.geteuid() != 0 or shutil.which("mount") is None:
        pytest.skip("mounting a tmpfs needs root")
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(path)],
                       capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip()}")


def _unmount(path: Path) -> None:
    subprocess.run(["umount", "-l", str(path)], capture_output=True)


def test_run_refuses_a_read_only_file_system_even_as_root(tmp_path, no_simulation):
    d = tmp_path / "ro"
    _mount_tmpfs(d, "size=1m,ro")
    try:
        _assert_one_error_line(invoke("run", *TINY, "-o", d / "x.h5"), "read-only")
        assert _listing(d) == []
    finally:
        _unmount(d)


@pytest.mark.parametrize("args, fragment", [
    (["--kind", "snapshot", "-o", "x.xyz"], "'.xyz'"),
    (["--kind", "snapshot", "-o", "nodir/x.png"], "does not exist"),
    (["--kind", "snapshot", "-o", "/proc/x.png"], "/proc"),
    (["--kind", "movie", "-o", "m.png"], ".gif"),
    (["--kind", "snapshot", "-o", "picture"], "no extension"),
])
def test_plot_refuses_an_output_it_cannot_write(in_tmp, args, fragment, monkeypatch):
    import ringbox.cli as cli_module

    def refuse(path):
        raise AssertionError("the run file was read before the output was checked")

    monkeypatch.setattr(cli_module, "_open", refuse)
    (in_tmp / "d").mkdir()
    before = _listing(in_tmp)
    _assert_one_error_line(invoke("plot", "run.h5", *args), fragment)
    assert _listing(in_tmp) == before


def test_plot_refuses_a_default_output_that_is_a_directory(in_tmp, reference):
    shutil.copyfile(reference.path, in_tmp / "r.h5")
    (in_tmp / "r-timeseries.png").mkdir()
    before = _listing(in_tmp)
    _assert_one_error_line(invoke("plot", "r.h5", "--kind", "all"), "r-timeseries.png")
    assert _listing(in_tmp) == before  # checked before the first figure


@pytest.mark.parametrize("args, fragment", [
    (["--json", "nodir/b.json"], "does not exist"),
    (["--json", "/proc/b.json"], "/proc"),
    (["--plot", "b.xyz"], "'.xyz'"),
    (["--plot", "nodir/b.png"], "does not exist"),
])
def test_bench_checks_its_outputs_before_any_work(in_tmp, monkeypatch, args, fragment):
    from ringbox.tools import bench

    def refuse(*a, **k):
        raise AssertionError("bench worked before checking its outputs")

    monkeypatch.setattr(bench, "kernel_table", refuse)
    monkeypatch.setattr(bench, "scaling_table", refuse)
    _assert_one_error_line(invoke("bench", "--no-rebound", *args), fragment)
    assert _listing(in_tmp) == []
    with pytest.raises(ConfigError):  # the library checks them too
        bench.main(rebound=False, **{args[0][2:] + "_path": args[1]})


def test_default_output_path_skips_names_with_a_lock_or_a_picture(tmp_path):
    first = runfile.default_output_path(tmp_path)
    _lock_of(first).write_text("")
    second = runfile.default_output_path(tmp_path)
    assert second != first
    second.with_suffix(".png").write_text("")
    third = runfile.default_output_path(tmp_path)
    assert third not in (first, second) and not third.exists()


# --- 2. damaged run files: one sentence from resume, analyze, plot and open_run -------------


def _edit(path, change):
    with h5py.File(path, "r+") as f:
        change(f)


def _set_attr(group, name, value):
    return lambda f: f[group].attrs.__setitem__(name, value)


def _replace(name, make):
    def change(f):
        old = f[name][...]
        del f[name]
        f[name] = make(old)
    return change


def _nan_pos(f):
    pos = f["checkpoint/pos"][...]
    pos[7, 1] = np.nan
    f["checkpoint/pos"][...] = pos


def _truncate(path):
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def _shorten_column(f):
    ds = f["timeseries/vx_rms"]
    ds.resize((ds.shape[0] - 1,))


def _first_snapshot(f):
    return f["snapshots"][sorted(f["snapshots"])[0]]


# name -> (damage of a copy of a good run file, whether open_run still reads it). Those it
# reads are damaged where only resume looks (the checkpoint) or where the CLI does (config).
DAMAGES = {
    "checkpoint without pos": (lambda p: _edit(p, lambda f: f["checkpoint"].__delitem__("pos")),
                               True),
    "checkpoint without t": (lambda p: _edit(p, lambda f: f["checkpoint"].attrs.__delitem__("t")),
                             True),
    "checkpoint pos (N, 2)": (lambda p: _edit(p, _replace("checkpoint/pos",
                                                          lambda a: a[:, :2])), True),
    "checkpoint with one NaN": (lambda p: _edit(p, _nan_pos), True),
    "checkpoint t a string": (lambda p: _edit(p, _set_attr("checkpoint", "t", "soon")), True),
    "checkpoint id float": (lambda p: _edit(p, _replace("checkpoint/id",
                                                        lambda a: a + 0.5)), True),
    "no checkpoint group": (lambda p: _edit(p, lambda f: f.__delitem__("checkpoint")), True),
    "config a list": (lambda p: _edit(p, _set_attr("/", "config", "[1, 2]")), False),
    "config a number": (lambda p: _edit(p, _set_attr("/", "config", "3.5")), False),
    "config not JSON": (lambda p: _edit(p, _set_attr("/", "config", "{not json")), False),
    "config of another program": (lambda p: _edit(p, _set_attr("/", "config", '{"a": 1}')),
                                  True),
    "no config": (lambda p: _edit(p, lambda f: f.attrs.__delitem__("config")), False),
    "no timeseries group": (lambda p: _edit(p, lambda f: f.__delitem__("timeseries")), False),
    "no snapshots group": (lambda p: _edit(p, lambda f: f.__delitem__("snapshots")), False),
    "unequal timeseries columns": (lambda p: _edit(p, _shorten_column), False),
    "a 2-D timeseries column": (lambda p: _edit(p, _replace("timeseries/t",
                                                            lambda a: a[:, None])), False),
    "snapshot without vel": (lambda p: _edit(p, lambda f: _first_snapshot(f).__delitem__("vel")),
                             False),
    "snapshot without t": (lambda p: _edit(p, lambda f: _first_snapshot(f).attrs.__delitem__(
        "t")), False),
    "snapshot pos (N, 2)": (lambda p: _edit(p, lambda f: _replace(
        f"snapshots/{sorted(f['snapshots'])[0]}/pos", lambda a: a[:, :2])(f)), False),
    "truncated": (_truncate, False),
    "a text file": (lambda p: p.write_text("not a run\n"), False),
    "zero bytes": (lambda p: p.write_bytes(b""), False),
}


@pytest.fixture(scope="module")
def good_run(tmp_path_factory):
    path = tmp_path_factory.mktemp("good") / "good.h5"
    Simulation(RingConfig(**dict(FAST, orbits=0.04))).run(output=path)
    return path


@pytest.mark.parametrize("damage", list(DAMAGES))
def test_a_damaged_run_file_gives_one_sentence(tmp_path, good_run, damage, monkeypatch):
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "run.h5"
    shutil.copyfile(good_run, path)
    make, readable = DAMAGES[damage]
    make(path)
    before, listing = path.read_bytes(), _listing(tmp_path)

    # the library: open_run reads it, or says why not in one sentence (a ConfigError)
    try:
        open_run(path)
    except ConfigError as e:
        assert not readable, f"open_run refused a file it should read: {e}"
        assert "\n" not in str(e) and str(path) in str(e)
    else:
        assert readable, "open_run read a damaged file without a word"

    # the command line: one line and exit 2 for what needs the damaged part, or a clean run
    _assert_one_error_line(invoke("resume", path), "run.h5")
    for command in (["analyze", path, "--json"], ["plot", path, "--kind", "snapshot"]):
        result = invoke(*command)
        if not readable or damage == "config of another program":
            _assert_one_error_line(result, "run.h5")
        else:  # only the checkpoint is damaged, and neither of these reads it
            assert result.exit_code == 0, result.output
    assert path.read_bytes() == before
    assert set(_listing(tmp_path)) - set(listing) <= {"run-snapshot-000002.png"}


def test_resume_refuses_a_checkpoint_with_one_nan(tmp_path, good_run):
    """It used to resume into NaN everywhere, with exit status 0."""
    path = tmp_path / "nan.h5"
    shutil.copyfile(good_run, path)
    _edit(path, _nan_pos)
    _assert_one_error_line(invoke("resume", path, "--orbits", "0.1"), "non-finite", "pos")
    with pytest.raises(ConfigError, match="non-finite"):
        Simulation.resume(path)


def test_plot_of_a_run_whose_last_snapshot_ran_away(tmp_path, good_run, monkeypatch):
    """A runaway state's diagnostic snapshot holds NaN: the correlation figure ended in a
    traceback ("Contour levels must be increasing"); now the figures that need a finite
    snapshot say so, and --kind all skips them with a note."""
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "away.h5"
    shutil.copyfile(good_run, path)

    def ran_away(f):
        ds = _first_snapshot(f).parent[sorted(f["snapshots"])[-1]]["pos"]
        ds[...] = np.full(ds.shape, np.nan)

    _edit(path, ran_away)
    _assert_one_error_line(invoke("plot", path, "--kind", "correlation"), "non-finite")
    result = invoke("plot", path, "--kind", "all")
    assert result.exit_code == 0, result.output
    assert "Traceback" not in result.stderr and "skipped the correlation figure" in result.stderr


# --- 3. the picture -------------------------------------------------------------------------


@pytest.mark.parametrize("z, nan", [(1e6 * 0.61, False), (5e4, False), (5e5, True)],
                         ids=["slab-1e6", "z-5e4", "with-a-nan"])
def test_the_picture_of_a_state_far_out_of_the_plane_draws(tmp_path, z, nan):
    """slab_thickness = 1e6 or v_init = 1e6: the edge-on panel at true scale was millions of
    pixels tall, and the run ended in a traceback after its file was written."""
    from PIL import Image

    from ringbox import plots

    rng = np.random.default_rng(1)
    pos = rng.uniform(-10, 10, (50, 3))
    pos[:, 2] *= z / 10
    if nan:
        pos[3] = np.nan  # a runaway state's diagnostic snapshot: drawn without it
    fig = plots.draw_snapshot(pos, 20.0, 20.0, 0.61, t=1.0)
    if nan:
        assert "1 not finite" in fig.axes[1].get_title()
    png = plots.save(fig, tmp_path / "far.png")
    with Image.open(png) as im:
        assert max(im.size) < 4000, im.size


def test_a_run_far_out_of_the_plane_ends_with_its_picture(in_tmp):
    (in_tmp / "v.toml").write_text("n = 30\nlx = 20.0\nly = 20.0\nv_init = 1e6\n"
                                   "integrator = 'sei'\norbits = 0.02\nsample_every = 0.001\n")
    result = invoke("run", "v.toml", "-o", "v.h5")
    assert result.exit_code == 0, result.output
    assert "picture:  v.png" in result.stdout and (in_tmp / "v.png").exists()


def test_a_picture_that_fails_is_skipped_with_a_note(in_tmp, monkeypatch):
    from ringbox import plots

    def fail(run, index=-1):
        raise ValueError("Image size of 1042x26175053 pixels is too large")

    monkeypatch.setattr(plots, "figure_snapshot", fail)
    result = invoke("run", *TINY, "-o", "x.h5")
    assert result.exit_code == 0, result.output
    notes = [line for line in result.stderr.splitlines() if line.startswith("ringbox: ")
             and not line.startswith("ringbox ")]
    assert notes == [result.stderr.strip().splitlines()[-1]]  # past the progress bar's remains
    assert notes[0].startswith("ringbox: note: the picture was skipped (Image size")
    assert "run file: x.h5" in result.stdout
    _committed_whole(in_tmp / "x.h5")
    assert not (in_tmp / "x.png").exists()


# --- 4. a full disk -------------------------------------------------------------------------


class _Fault:
    """OSError(code) from ``obj.name``'s call number ``which`` (0, 1, ...) during commit number
    ``nth`` (1: the commit at t = 0) of every RunWriter; the other calls go through."""

    def __init__(self, monkeypatch, obj, name, which=0, nth=3, code=errno.ENOSPC):
        self.hits, self.commits, self.calls, self.active = 0, 0, 0, False
        original = getattr(obj, name)
        commit = RunWriter.commit
        fault = self

        def failing(*args, **kwargs):
            if fault.active:
                fault.calls += 1
                if fault.calls - 1 == which:
                    fault.hits += 1
                    raise OSError(code, os.strerror(code))
            return original(*args, **kwargs)

        def counting(writer, *args, **kwargs):
            fault.commits += 1
            fault.active, fault.calls = fault.commits == nth, 0
            try:
                return commit(writer, *args, **kwargs)
            finally:
                fault.active = False

        monkeypatch.setattr(obj, name, failing)
        monkeypatch.setattr(RunWriter, "commit", counting)


# each write of a commit: the space reserved, the copy, HDF5's writes, the fsync, the replace,
# the directory's fsync (after the replace: that commit is in the file)
WRITES = {
    "reserve": (os, "posix_fallocate", 0),
    "copy": (shutil, "copyfileobj", 0),
    "hdf5 new dataset": (h5py.Group, "__setitem__", 0),
    "hdf5 write": (h5py.Dataset, "__setitem__", 0),
    "hdf5 resize": (h5py.Dataset, "resize", 0),
    "fsync": (os, "fsync", 0),
    "replace": (os, "replace", 0),
    "directory fsync": (os, "fsync", 1),
}


@pytest.mark.parametrize("write", list(WRITES))
def test_a_full_disk_at_each_write_of_a_commit(tmp_path, reference, monkeypatch, write):
    if write == "reserve" and not hasattr(os, "posix_fallocate"):
        pytest.skip("no posix_fallocate here")
    path = tmp_path / "run.h5"
    with monkeypatch.context() as m:
        fault = _Fault(m, *WRITES[write])
        with pytest.raises(OSError) as err:
            Simulation(RingConfig(**FAST)).run(output=path)
    assert fault.hits == 1, "the fault was never injected"
    assert err.value.errno == errno.ENOSPC and str(path) in str(err.value)
    assert "\n" not in str(err.value)
    run = _committed_whole(path)
    committed = write == "directory fsync"  # the third commit is in the file
    assert run.checkpoint["t"] == pytest.approx((0.04 if committed else 0.02) * TWO_PI)
    # freed space: resume gives the run that never stopped
    Simulation.resume(path).run()
    _assert_same_run(open_run(path), reference)
    _assert_same_checkpoint(open_run(path), reference)
    assert np.array_equal(open_run(path).snapshot_times, reference.snapshot_times)
    assert _listing(tmp_path) == ["run.h5"]


def test_a_full_disk_while_the_file_is_created(tmp_path, monkeypatch):
    monkeypatch.setattr(os, "fsync", lambda fd: (_ for _ in ()).throw(
        OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))))
    with pytest.raises(OSError) as err:
        RunWriter.create(tmp_path / "new.h5", {"a": 1})
    assert err.value.errno == errno.ENOSPC
    assert _listing(tmp_path) == []


def test_a_full_disk_before_the_first_commit_says_there_is_nothing_to_resume(in_tmp,
                                                                             monkeypatch):
    def full(tmp, data):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(durable, "write_new", full)
    result = invoke("run", *TINY, "-o", "x.h5")
    assert result.exit_code == 74, result.output
    last = result.stderr.strip().splitlines()[-1]
    assert last.startswith("ringbox: error: ") and "nothing to resume" in last, result.stderr
    assert _listing(in_tmp) == []


def test_a_full_disk_ends_the_command_with_one_line(in_tmp, monkeypatch):
    _Fault(monkeypatch, os, "replace", nth=2)
    result = invoke("run", *TINY, "--checkpoint-every", "0.01", "-o", "x.h5")
    assert result.exit_code == 74, result.output
    last = result.stderr.strip().splitlines()[-1]  # past the progress bar's remains
    assert last.startswith("ringbox: error: ") and last.endswith("."), result.stderr
    for fragment in ("x.h5", "No space left", "ringbox resume x.h5"):
        assert fragment in last, last
    assert "Traceback" not in result.stderr and result.stderr.count("ringbox: error") == 1
    _committed_whole(in_tmp / "x.h5")
    assert _listing(in_tmp) == ["x.h5"]


def test_commit_bound_holds_for_commits_of_many_shapes(tmp_path):
    """A commit must never write past the space it reserved: its growth measured against
    commit_bound, for snapshots small and large, many rows, many snapshots, a resume's drop."""
    rng = np.random.default_rng(0)
    margins = []
    for n, n_snaps, n_rows in [(10, 0, 1), (500, 5, 13), (500, 1, 3000), (5000, 2, 20),
                               (3, 200, 5)]:
        path = tmp_path / f"g{n}-{n_snaps}.h5"
        w = RunWriter.create(path, {"a": 1})
        t = 0.0
        for k in range(4):
            if k == 3:
                w.drop_after(t / 2)
                w.set_config({"a": 2, "long": "x" * 5000})
            for _ in range(n_rows):
                t += 1.0
                w.append_sample({"t": t, "vx_rms": 1.0, "n_collisions": 3})
            for _ in range(n_snaps):
                w.add_snapshot(t, rng.random((n, 3)), rng.random((n, 3)), np.arange(n))
            ck = {"pos": rng.random((n, 3)), "vel": rng.random((n, 3)), "id": np.arange(n),
                  "t": t, "rng_state": json.dumps({"s": 2**100}), "warnings": [{"a": 1}]}
            before, bound = os.path.getsize(path), w.commit_bound(ck)
            w.commit(ck)
            margins.append(bound - (os.path.getsize(path) - before))
        w.close()
    assert min(margins) > 0, margins


def test_a_real_full_disk_stops_the_run_whole_and_resumable(tmp_path):
    """A 2 MiB tmpfs: the run used to end in h5py tracebacks and a segfault (exit 139), with a
    .tmp left filling the disk, and resume in place segfaulted again."""
    disk = tmp_path / "disk"
    _mount_tmpfs(disk, "size=2m")
    try:
        args = ["--n", "300", "--lx", "30", "--ly", "30", "--integrator", "sei", "--orbits",
                "0.08", "--snapshot-every", "0.001", "--checkpoint-every", "0.01"]
        ref = _complete(_ringbox_cmd("run", *args, "-o", str(tmp_path / "ref.h5")))
        assert ref.returncode == 0, ref.stderr
        path = disk / "run.h5"
        for command in (["run", *args, "-o", str(path)], ["resume", str(path)]):
            r = _complete(_ringbox_cmd(*command))
            assert r.returncode == 74, (r.returncode, r.stderr[-2000:])
            last = r.stderr.strip().splitlines()[-1]
            assert last.startswith("ringbox: error: ") and "No space left" in last, r.stderr
            assert "Traceback" not in r.stderr
            assert _listing(disk) == ["run.h5"]
            run = _committed_whole(path)
            assert run.checkpoint["t"] < 0.08 * TWO_PI
        subprocess.run(["mount", "-o", "remount,size=64m", str(disk)], check=True)
        r = _complete(_ringbox_cmd("resume", str(path)))
        assert r.returncode == 0, r.stderr
        run, ref_run = open_run(path), open_run(tmp_path / "ref.h5")
        _assert_same_run(run, ref_run)
        _assert_same_checkpoint(run, ref_run)
        assert np.array_equal(run.snapshot_times, ref_run.snapshot_times)
    finally:
        _unmount(disk)


# --- 5. two writers -------------------------------------------------------------------------


TWO_ARGS = ["--n", "200", "--lx", "30", "--ly", "30", "--integrator", "sei", "--sample-every",
            "0.016", "--checkpoint-every", "0.05"]


def _two_cmd(path, *extra, orbits=0.3):
    return _ringbox_cmd("run", *TWO_ARGS, "--orbits", str(orbits), "-o", str(path), *extra)


@pytest.fixture(scope="module")
def two_reference(tmp_path_factory):
    path = tmp_path_factory.mktemp("two") / "ref.h5"
    r = _complete(_two_cmd(path))
    assert r.returncode == 0, r.stderr
    return open_run(path)


def _wait_for_writer(proc, path, commits=2, timeout=120.0):
    """Until proc has made ``commits`` commits of path (creation included); then stop it
    (SIGSTOP), so that it holds the file (its lock) as long as the test needs."""
    def version():
        try:
            st = os.stat(path)
        except FileNotFoundError:
            return None
        return st.st_ino, st.st_mtime_ns

    deadline = time.monotonic() + timeout
    seen, last = 0, version()  # a resume's first change is its first commit
    while time.monotonic() < deadline and proc.poll() is None:
        v = version()
        if v != last:
            seen, last = seen + 1, v
        if seen >= commits:
            proc.send_signal(signal.SIGSTOP)
            return
        time.sleep(0.002)
    raise AssertionError(f"the writer ended or stalled (status {proc.poll()})")


@pytest.mark.parametrize("first", ["run", "resume"])
def test_a_second_writer_is_refused_and_the_first_run_is_intact(tmp_path, two_reference,
                                                                 first):
    path = tmp_path / "run.h5"
    if first == "resume":  # a run stopped at 0.1 orbits, then resumed
        assert _complete(_two_cmd(path, orbits=0.1)).returncode == 0
        proc = _start(_ringbox_cmd("resume", str(path), "--orbits", "0.3"))
        commits = 1
    else:
        proc = _start(_two_cmd(path))
        commits = 2
    try:
        _wait_for_writer(proc, path, commits)
        for second in (_two_cmd(path, "--force", "--seed", "2"),
                       _ringbox_cmd("resume", str(path), "--orbits", "0.3")):
            r = _complete(second)
            assert r.returncode == 2, r.stderr
            assert r.stderr.startswith("ringbox: error: ") and r.stderr.count("\n") == 1
            assert str(path) in r.stderr and f"pid {proc.pid}" in r.stderr, r.stderr
        assert _lock_of(path).exists()
        # readers never take the lock
        assert open_run(path).config["seed"] == 1
    finally:
        proc.send_signal(signal.SIGCONT)
    assert proc.wait(timeout=300) == 0
    run = _committed_whole(path)
    _assert_same_run(run, two_reference)
    _assert_same_checkpoint(run, two_reference)
    assert run.config == two_reference.config


def test_a_killed_writer_leaves_no_stuck_lock(tmp_path, two_reference):
    path = tmp_path / "run.h5"
    proc = _start(_two_cmd(path))
    _wait_for_writer(proc, path, commits=2)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert _lock_of(path).exists()  # stale, but nobody holds it
    r = _complete(_ringbox_cmd("resume", str(path)))
    assert r.returncode == 0, r.stderr
    run = _committed_whole(path)
    _assert_same_run(run, two_reference)
    _assert_same_checkpoint(run, two_reference)


_HOLDER = """
import sys, time
from ringbox.core.runfile import RunWriter
w = RunWriter.reopen(sys.argv[1])
print("holding", flush=True)
time.sleep(600)
"""


def test_writers_in_one_process_and_in_two(tmp_path):
    import sys

    path = tmp_path / "run.h5"
    w1 = RunWriter.create(path, {"a": 1})
    w1.commit({"t": 1.0})
    w2 = RunWriter.reopen(path)  # this process's newer writer takes the file over
    with pytest.raises(ConfigError, match="Another writer"):
        w1.commit({"t": 2.0})
    w2.close()
    assert not _lock_of(path).exists()
    w2.commit({"t": 3.0})  # takes the file back: it is still the one it last wrote
    w2.close()
    RunWriter.create(path, {"b": 2}, force=True).close()
    with pytest.raises(ConfigError, match="changed since"):
        w2.commit({"t": 4.0})
    assert open_run(path).config == {"b": 2}

    holder = subprocess.Popen([sys.executable, "-c", _HOLDER, str(path)],
                              stdout=subprocess.PIPE, text=True,
                              env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    try:
        assert holder.stdout.readline().strip() == "holding"
        with pytest.raises(ConfigError, match=f"pid {holder.pid}"):
            RunWriter.reopen(path)
        with pytest.raises(ConfigError, match=f"pid {holder.pid}"):
            RunWriter.create(path, {"c": 3}, force=True)
        assert open_run(path).config == {"b": 2}
    finally:
        holder.kill()
        holder.wait()
        holder.stdout.close()
    with RunWriter.reopen(path) as w:  # the kernel dropped the dead holder's lock
        w.commit({"t": 5.0})
    assert open_run(path).checkpoint == {"t": 5.0}
    assert _listing(tmp_path) == ["run.h5"]
