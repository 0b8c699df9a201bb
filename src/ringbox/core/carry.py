"""A compact run file that carries a long run across machines (docs/carry.md).

A session's machine keeps only what git holds, and a run file grows by a full snapshot (2.4 MB
at N 42780) per snapshot cadence. ``pack`` writes a *carried* copy of a run file that is itself
a valid run file (``open_run`` reads it, ``Simulation.resume`` continues it bit for bit) and
small enough to commit:

- the root attributes (config, provenance) and the whole timeseries, as they are;
- the checkpoint, exact (the same dtypes and bits: only lossless compression);
- ``/particles`` (the radii and masses of a size distribution), exact;
- only the snapshots the analysis uses (``select_snapshots``), stored as float32 by default
  (|x32 - x| <= 2^-24 |x|, round to nearest; each such snapshot's largest error is in its
  attributes), with their original names, so that the snapshots a resumed run adds are
  numbered as in the run that never stopped;
- all of it gzip-compressed with the shuffle filter; the root attribute ``carry`` (JSON) lists
  each pack: when, from what, the rule and what it kept.

On the new machine the carried file is copied to the working path under runs/ (``working_copy``,
``adopt``; a plain ``cp`` does as well) and resumed there; the working file goes on growing as
any run file does, and is packed again at the end of the session. Every write goes through the
run file's own machinery: the writer lock (core/filelock.py), a temporary written in full,
fsynced and published by ``os.replace`` (core/durable.py), so a kill leaves the old file or the
new one, never part of one.

Where carried files live: ``carried_path`` mirrors runs/ in docs/carried/ (``RUNS_ROOT``,
``CARRY_ROOT``; ``.gitignore`` ignores ``*.h5`` but not ``docs/**/*.h5``), so
runs/reproduction/table3/n42780.h5 is carried as docs/carried/reproduction/table3/n42780.h5.
"""

from __future__ import annotations

import datetime
import io
import json
import math
import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import NamedTuple

import h5py
import numpy as np

from . import durable, units
from .config import ConfigError
from .filelock import drop_lock, take_lock
from .runfile import (
    _FILE_SPACE,
    SCALE_ATTRS,
    RunFileWriteError,
    check_output,
    describe_timeseries,
    open_run,
    write_image,
)

# Snapshots kept by default: the first cadence times after the relaxation, evenly spaced over
# the run to its end, at most this many (plus the last). At N 42780 a float32 snapshot packs
# to 0.94 MB, the checkpoint to 2.8 MB (SEI) or 3.7 MB (Hermite's jerk): 8 keep a carried file
# near 11 MB, and every snapshot of Table 3's 10-orbit runs after 3 orbits (8 of them).
DEFAULT_SNAPSHOTS = 8
SNAPSHOT_DTYPES = ("float32", "float64")  # how pos and vel of the kept snapshots are stored
# float32 round to nearest: |x32 - x| <= 2^-24 |x| (the unit roundoff of a 24-bit significand)
FLOAT32_UNIT_ROUNDOFF = 2.0**-24
# gzip level 4 (h5py's default): levels 6 and 9 came out 0.3-0.4% smaller on N 42780's
# snapshots, for up to 3x the time; random floats leave gzip little to find either way.
GZIP_LEVEL = 4
# A snapshot time counts as on the snapshot cadence within this fraction of the cadence (the
# final snapshot of a run whose end is off the cadence is not).
ON_CADENCE_TOL = 1e-6
# Relative slack of the rule's time comparisons, the analysis' own for "t >= t_min"
# (paper/summary.py snapshots_after): cadence times a float's last bits apart are one.
TIME_SLACK = 1e-9

RUNS_ROOT = Path("runs")  # where working run files live (gitignored), relative to the repo root
CARRY_ROOT = Path("docs") / "carried"  # where carried files live, mirroring RUNS_ROOT
CARRY_ATTR = "carry"  # root attribute: JSON list of the packs this file went through
WALL_SUFFIX = ".wall"  # tools/sweep.py's record of the wall time spent on a run file

_COMPRESSION = dict(compression="gzip", compression_opts=GZIP_LEVEL, shuffle=True)


class Packed(NamedTuple):
    """What ``pack`` wrote."""

    path: Path
    bytes: int  # the carried file's size
    source_bytes: int  # the run file's size
    parts: dict  # bytes stored per group: timeseries, snapshots, checkpoint, particles
    kept: tuple  # names of the snapshots kept, in time order
    times: np.ndarray  # their times (1/Omega)
    n_source: int  # snapshots in the run file
    t_after: float | None  # start of the analysis used by the rule (1/Omega), None: not used
    dtype: str  # how pos and vel of the kept snapshots are stored
    max_error: dict  # largest |stored - exact| of pos and vel over the kept snapshots
    checkpoint_t: float  # the checkpoint's time (1/Omega)
    rows: int  # timeseries rows


# --- the rule -------------------------------------------------------------------------------


def select_snapshots(times, *, snapshot_every: float, orbits: float,
                     snapshots=DEFAULT_SNAPSHOTS, t_after: float | None = None,
                     checkpoint_t: float | None = None) -> np.ndarray:
    """Indices (into ``times``, in time order) of the snapshots a carried file keeps.

    ``snapshots`` an int K: the snapshot cadence times from ``t_after`` (1/Omega; the start of
    the analysis) to the run's end (``orbits``), thinned to every m-th, m = ceil(n / K) for the
    n such times, counted from the first: at most K, evenly spaced over the whole run, and the
    same ones at every pack of a run carried through many sessions. Of those, the ones the
    file holds are kept. ``"all"``: every snapshot. A sequence: those indices (negative ones
    from the end). Always kept besides: the last snapshot at or before ``checkpoint_t`` (the
    analysis' KS test and the picture use it, and a resumed run numbers its new snapshots
    after it, as the run that never stopped does) and any after it (the state of a runaway).
    """
    times = np.asarray(times, dtype=np.float64)
    n = len(times)
    keep = np.zeros(n, dtype=bool)
    if isinstance(snapshots, str):
        if snapshots != "all":
            raise ConfigError(f"snapshots must be a whole number >= 1, 'all' or a list of "
                              f"snapshot indices; got {snapshots!r}.")
        keep[:] = True
    elif isinstance(snapshots, int | np.integer) and not isinstance(snapshots, bool):
        if snapshots < 1:
            raise ConfigError(f"snapshots must be at least 1, got {snapshots}.")
        keep = _on_the_grid(times, snapshot_every, orbits, int(snapshots), t_after)
    else:
        keep[_indices(snapshots, n)] = True
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    t_ck = times[-1] if checkpoint_t is None else checkpoint_t
    before = np.flatnonzero(times <= t_ck + TIME_SLACK * max(1.0, abs(t_ck)))
    keep[before[-1] if len(before) else 0] = True
    keep[times > t_ck + TIME_SLACK * max(1.0, abs(t_ck))] = True
    return np.flatnonzero(keep)


def _on_the_grid(times, snapshot_every, orbits, k, t_after):
    every = float(snapshot_every) * units.T_ORBIT
    t_after = 0.0 if t_after is None else float(t_after)
    first = math.ceil(t_after / every - TIME_SLACK)  # index of the first cadence time kept
    last = math.floor(float(orbits) * units.T_ORBIT / every + TIME_SLACK)
    stride = max(1, math.ceil((last - first + 1) / k))
    i = np.rint(times / every)
    on = np.abs(times / every - i) <= ON_CADENCE_TOL
    return on & (i >= first) & ((i - first) % stride == 0)


def _indices(snapshots, n: int) -> np.ndarray:
    try:
        given = list(snapshots)
        idx = [int(i) for i in given if not isinstance(i, bool) and int(i) == i]
        ok = len(idx) == len(given)
    except (TypeError, ValueError, OverflowError):  # not iterable, not numbers, inf
        ok = False
    if not ok:
        raise ConfigError(f"snapshots must be a whole number >= 1, 'all' or a list of "
                          f"snapshot indices; got {snapshots!r}.")
    bad = [i for i in idx if not -n <= i < n]
    if bad:
        raise ConfigError(f"snapshots holds the index {bad[0]}, outside the run's {n} "
                          "snapshots.")
    return np.array(idx, dtype=np.int64) % n


def relaxation_start(run) -> float | None:
    """The analysis' start when none is given (paper/summary.py ``equilibrium_start``): the
    MSER relaxation time of vx_rms (1/Omega), None without a timeseries. Of a partial run it
    is at most half of what the run has reached, so never later than the finished run's."""
    from ..analysis.dispersion import relaxation_time  # numpy only: no heavy import

    ts = run.timeseries
    if not ts.n_rows or "vx_rms" not in ts:
        return None
    return float(relaxation_time(ts.t, ts.vx_rms))


# --- pack -----------------------------------------------------------------------------------


def pack(run_path, out_path, *, snapshots=DEFAULT_SNAPSHOTS, after_orbits: float | None = None,
         dtype: str = "float32", force: bool = False) -> Packed:
    """Write the carried file of the run file at ``run_path`` to ``out_path`` (see the module
    docstring); returns what it wrote.

    ``snapshots``: K, ``"all"`` or a list of indices (``select_snapshots``); ``after_orbits``:
    the start of the analysis in orbits (an experiment's ``t_min_orbits``), default the MSER
    relaxation time of the run's vx_rms; ``dtype``: ``"float32"`` (default) or ``"float64"``
    for the kept snapshots' pos and vel (a snapshot already float32 stays so). Errors are
    ConfigError, one sentence: no checkpoint, a bad argument, a file that is not a run file
    (``RunFileError``), another writer of ``out_path`` (``RunFileBusy``); FileExistsError if
    ``out_path`` exists and ``force`` is false; RunFileWriteError if it cannot be written.
    """
    run_path, out_path = Path(run_path), Path(out_path)
    if dtype not in SNAPSHOT_DTYPES:
        raise ConfigError(f"dtype must be one of {', '.join(SNAPSHOT_DTYPES)}; got {dtype!r}.")
    if after_orbits is not None and not (_is_real(after_orbits) and after_orbits >= 0):
        raise ConfigError(f"after_orbits must be a number >= 0 (orbits), got {after_orbits!r}.")
    run = open_run(run_path)  # RunFileError, one sentence, for anything that is not a run file
    if not run.checkpoint:
        raise ConfigError(f"'{run_path}' holds no checkpoint, so a carried copy could not be "
                          "resumed; run it to its first checkpoint first.")
    if out_path.exists() and os.path.samefile(out_path, run_path):
        raise ConfigError(f"The carried file '{out_path}' is the run file itself; give another "
                          "output.")
    cfg = run.ring_config()
    t_after = (float(after_orbits) * units.T_ORBIT if after_orbits is not None
               else relaxation_start(run))
    check_output(out_path, force=force)
    lock, fresh = take_lock(out_path)
    try:
        # One open of the run file for everything copied: a live writer replaces it by
        # os.replace, so this handle reads one version throughout.
        with h5py.File(run_path, "r") as src:
            names = sorted(src["snapshots"])
            times = np.array([float(src["snapshots"][k].attrs["t"]) for k in names])
            checkpoint_t = float(src["checkpoint"].attrs["t"])
            idx = select_snapshots(times, snapshot_every=cfg.snapshot_every, orbits=cfg.orbits,
                                   snapshots=snapshots, t_after=t_after,
                                   checkpoint_t=checkpoint_t)
            kept = tuple(names[i] for i in idx)
            record = {"packed_at": datetime.datetime.now().astimezone().isoformat(
                          timespec="seconds"),
                      "from": os.fspath(run_path), "from_bytes": os.path.getsize(run_path),
                      "checkpoint_t": checkpoint_t, "rule": _rule(snapshots),
                      "after_t": t_after, "snapshot_dtype": dtype,
                      "snapshots_in_source": len(names), "kept": list(kept)}
            image = io.BytesIO()
            with h5py.File(image, "w", **_FILE_SPACE) as dst:
                max_error = _copy(src, dst, kept, dtype, record)
                parts = _stored_bytes(dst)
                rows = max((ds.shape[0] for ds in dst["timeseries"].values()), default=0)
        write_image(out_path, image)
    finally:
        if fresh:
            drop_lock(out_path, lock)
    _copy_wall(run_path, out_path)
    return Packed(out_path, os.path.getsize(out_path), record["from_bytes"], parts, kept,
                  times[idx], len(names), t_after, dtype, max_error, checkpoint_t, rows)


def _is_real(x) -> bool:
    return isinstance(x, int | float | np.integer | np.floating) and not isinstance(x, bool) \
        and math.isfinite(x)


def _rule(snapshots) -> str:
    if isinstance(snapshots, str):
        return "all"
    if isinstance(snapshots, int | np.integer):
        return f"at most {int(snapshots)} evenly spaced from the analysis start, and the last"
    return "the given indices, and the last"


def _copy(src: h5py.File, dst: h5py.File, kept, dtype: str, record: dict) -> dict:
    """The carried file's content, from src into dst; returns the largest errors of the
    snapshots stored in float32."""
    for key in src.attrs:
        if key != CARRY_ATTR:
            _copy_attr(src.attrs, dst.attrs, key)
    history = json.loads(src.attrs[CARRY_ATTR]) if CARRY_ATTR in src.attrs else []
    dst.attrs[CARRY_ATTR] = json.dumps([*history, record])
    # the groups RunWriter.create makes, in its order (track_order: columns as written)
    ts = dst.create_group("timeseries", track_order=True)
    snaps = dst.create_group("snapshots", track_order=True)
    ck = dst.create_group("checkpoint", track_order=True)
    for name, ds in src["timeseries"].items():
        # resizable and chunked as RunWriter writes them, so a resumed run appends to them
        out = ts.create_dataset(name, data=ds[...], maxshape=(None,),
                                chunks=ds.chunks or True, fillvalue=ds.fillvalue,
                                **_COMPRESSION)
        # the dimension-scale attributes are references into src: describe_timeseries makes
        # them anew in dst
        _copy_attrs(ds.attrs, out.attrs, skip=SCALE_ATTRS)
    describe_timeseries(ts)
    max_error = {"pos": 0.0, "vel": 0.0}
    for name in kept:
        g, out = src["snapshots"][name], snaps.create_group(name)
        _copy_attrs(g.attrs, out.attrs)
        for key in ("pos", "vel"):
            exact = g[key][...]
            stored = exact.astype(np.float32) if dtype == "float32" else exact
            out.create_dataset(key, data=stored, **_COMPRESSION)
            if stored.dtype != exact.dtype:  # a float32 already carried keeps its own error
                err = float(np.max(np.abs(stored.astype(np.float64) - exact), initial=0.0))
                out.attrs[f"{key}_max_error"] = err
                out.attrs["stored_from"] = "float64"
                out.attrs["error_bound"] = "|stored - exact| <= 2^-24 |exact| (float32)"
            max_error[key] = max(max_error[key], float(out.attrs.get(f"{key}_max_error", 0.0)))
        out.create_dataset("id", data=g["id"][...], **_COMPRESSION)
    _copy_group(src["checkpoint"], ck)
    if "particles" in src:
        _copy_group(src["particles"], dst.create_group("particles"))
    return max_error


def _copy_group(g: h5py.Group, out: h5py.Group) -> None:
    """Datasets and attributes exactly (the same dtypes and bits), the datasets compressed."""
    _copy_attrs(g.attrs, out.attrs)
    for key, ds in g.items():
        data = ds[...]
        kw = _COMPRESSION if data.ndim else {}  # scalars cannot be chunked
        out.create_dataset(key, data=data, dtype=ds.dtype, **kw)
        _copy_attrs(ds.attrs, out[key].attrs)


def _copy_attrs(attrs, out, skip=frozenset()) -> None:
    for key in attrs:
        if key not in skip:
            _copy_attr(attrs, out, key)


def _copy_attr(attrs, out, key: str) -> None:
    # with the stored type, so that strings stay the strings and numbers the numbers they were
    out.create(key, attrs[key], dtype=attrs.get_id(key).dtype)


def _stored_bytes(f: h5py.File) -> dict:
    out = {}
    for group in ("timeseries", "snapshots", "checkpoint", "particles"):
        size = 0
        if group in f:
            def add(_name, obj):
                nonlocal size
                if isinstance(obj, h5py.Dataset):
                    size += obj.id.get_storage_size()
            f[group].visititems(add)
        out[group] = size
    return out


def _copy_wall(src: Path, dst: Path, *, replace: bool = True) -> None:
    """The ``.wall`` record beside src (tools/sweep.py: the run's cost in the reports), beside
    dst too; written whole and published like the run file."""
    wall, out = src.with_suffix(WALL_SUFFIX), dst.with_suffix(WALL_SUFFIX)
    if not wall.is_file() or (out.exists() and not replace):
        return
    tmp = out.with_name(out.name + ".tmp")
    try:
        durable.write_new(tmp, wall.read_bytes())
        durable.publish(tmp, out)
    except OSError:
        durable.remove(tmp)  # the record is a courtesy: the run file is what counts


# --- on the new machine ---------------------------------------------------------------------


def carried_path(run_path, *, runs_root=RUNS_ROOT, carry_root=CARRY_ROOT) -> Path | None:
    """Where the run file at ``run_path`` is carried: its place under ``runs_root`` mirrored
    under ``carry_root`` (both relative to the current directory, the repository's root, as
    runs/ is); None when the run file is not under ``runs_root``."""
    run_path, runs_root = Path(os.path.abspath(run_path)), Path(os.path.abspath(runs_root))
    try:
        rest = run_path.relative_to(runs_root)
    except ValueError:
        return None
    return Path(carry_root) / rest


def working_copy(carry_path, run_path, *, force: bool = False) -> Path:
    """Copy the carried file at ``carry_path`` to ``run_path`` (its directory made if need be),
    the working file a resume continues, with its ``.wall`` record unless one is there; returns
    ``run_path``. ConfigError (one sentence) when the carried file is not a run file or holds
    no checkpoint; FileExistsError when ``run_path`` exists and ``force`` is false."""
    carry_path, run_path = Path(carry_path), Path(run_path)
    run = open_run(carry_path)
    if not run.checkpoint:
        raise ConfigError(f"The carried file '{carry_path}' holds no checkpoint to resume "
                          "from.")
    run_path.parent.mkdir(parents=True, exist_ok=True)
    check_output(run_path, force=force)
    lock, fresh = take_lock(run_path)
    tmp = run_path.with_name(run_path.name + ".tmp")
    try:
        try:
            durable.copy_reserved(carry_path, tmp, os.path.getsize(carry_path))
            durable.fsync_path(tmp)
            durable.publish(tmp, run_path)
        except OSError as e:
            durable.remove(tmp)
            raise RunFileWriteError(run_path, e) from e
    finally:
        if fresh:
            drop_lock(run_path, lock)
    _copy_wall(carry_path, run_path, replace=False)
    return run_path


def resume(carry_path, run_path, *, force: bool = False):
    """``working_copy`` then ``Simulation.resume`` of the copy: a simulation ready to ``run``
    on, which writes the working file."""
    from .simulation import Simulation

    return Simulation.resume(working_copy(carry_path, run_path, force=force))


def adopt(run_path, carry_path=None) -> str:
    """Bring in the carried file of a run file that is missing (a new machine): 'copied' when
    it was, 'none' when there is no carried file, 'present' when the run file exists (it is
    never replaced: it may hold more than the carried one). ``carry_path`` defaults to
    ``carried_path(run_path)``."""
    run_path = Path(run_path)
    carry_path = carried_path(run_path) if carry_path is None else Path(carry_path)
    if carry_path is None or not carry_path.is_file():
        return "none"
    if run_path.exists():
        return "present"
    working_copy(carry_path, run_path)
    return "copied"


def adopt_missing(run_paths: Iterable) -> list[Path]:
    """``adopt`` each run file; returns those copied in."""
    return [Path(p) for p in run_paths if adopt(p) == "copied"]


def describe(packed: Packed) -> Sequence[str]:
    """What a carried file holds, as lines for the command line and the docs."""
    mb = 1e-6
    times = ", ".join(f"{t / units.T_ORBIT:.4g}" for t in packed.times)
    err = ("exact (float64)" if packed.dtype == "float64" and not any(packed.max_error.values())
           else f"float32, largest error pos {packed.max_error['pos']:.2g} r_h, vel "
                f"{packed.max_error['vel']:.2g} r_h Omega")
    after = ("" if packed.t_after is None
             else f"; analysis start {packed.t_after / units.T_ORBIT:.4g} orbits")
    p = packed.parts
    return [
        f"{packed.path}: {packed.bytes * mb:.2f} MB (the run file {packed.source_bytes * mb:.2f}"
        " MB)",
        f"  checkpoint at t = {packed.checkpoint_t / units.T_ORBIT:.6g} orbits, exact "
        f"({p['checkpoint'] * mb:.2f} MB); timeseries, {packed.rows} rows "
        f"({p['timeseries'] * mb:.2f} MB)"
        + (f"; particles ({p['particles'] * mb:.2f} MB)" if p["particles"] else ""),
        f"  {len(packed.kept)} of {packed.n_source} snapshots ({p['snapshots'] * mb:.2f} MB), "
        f"t = {times} orbits{after}; {err}",
    ]
