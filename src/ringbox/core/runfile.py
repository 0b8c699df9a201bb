"""The HDF5 run file: one file per run, written only by whole-file atomic replacement.

Layout::

    /                 attrs: config (JSON of the resolved config), description, units_system
                      (Hill units: r_h, 1/Omega, one orbit 2 pi), ringbox_version,
                      numpy_version, numba_version, h5py_version, threads, start_time (ISO),
                      hostname, python_version, and any extra attributes the caller gives
    /timeseries/NAME  equal-length 1-D datasets (resizable, chunked), one per column; t is
                      their HDF5 dimension scale (attr orbit = 2 pi), so netCDF readers see a
                      table with coordinate t (``describe_timeseries``)
    /snapshots/000012 pos (N, 3) f8, vel (N, 3) f8 (full rotating-frame velocities), id (N,) i8;
                      attrs t (1/Omega), t_units; names are zero-padded indices in time order
    /particles        with a size distribution only: id (N,) i8, radius (N,) f8 (r_h), mass (N,)
                      f8 (Hill units: the largest particle's is 3/2), each with attr units; fixed
                      for the run, so snapshots stay pos, vel and id
    /checkpoint       the latest restartable state: arrays as datasets, scalars and strings as
                      attributes (dicts and lists as JSON strings, named in attr ``__json__``)

Every dataset has attributes ``units`` (Hill units; "" for a dimensionless number or a count)
and ``description`` (one line), from ``TIMESERIES_COLUMNS``, ``SNAPSHOT_FIELDS``,
``CHECKPOINT_FIELDS`` and ``_PARTICLE_FIELDS``. A file written before them reads as well (the
reader falls back on those tables), and a commit with rows adds them to its timeseries.

Robustness: the run file is never modified in place. HDF5 gives no atomic group replacement, and
a file open for writing can be left unreadable by a kill, so every ``RunWriter.commit`` copies
PATH to ``PATH.tmp``, opens the copy, appends the buffered timeseries rows and snapshots, replaces
the checkpoint group, closes and fsyncs the copy, and ``os.replace``s it over PATH (then fsyncs the
directory). A SIGKILL at any moment therefore leaves PATH as either the previous or the new
complete file, always readable, with a checkpoint consistent with its timeseries and snapshots.
A stale ``PATH.tmp`` from a killed commit is simply overwritten by the next one. Between commits,
rows and snapshots are buffered in memory, so a kill loses at most what was not yet committed.
A commit costs a copy of the whole file; the file is kept free of leaked space by HDF5's
persistent free-space tracking, so rewriting the checkpoint each commit does not grow it.
Readers (``open_run``) read what they need and close the file, so a live run can be inspected.

Every failure of a commit (reserve, copy, HDF5, fsync, replace) removes ``PATH.tmp``, keeps PATH
and the buffer as they were and raises ``RunFileWriteError``, one sentence.

A full disk: core/durable.py (space reserved before HDF5 writes, so it never sees a failed write).
Two writers: core/filelock.py (an ``flock`` on ``PATH.writer.lock``; ``RunFileBusy``).
"""

from __future__ import annotations

import datetime
import io
import json
import math
import os
import platform
import socket
import weakref
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import NamedTuple

import h5py
import numpy as np

from . import durable, units
from .config import ConfigError
from .filelock import RunFileBusy, WriterLock, drop_lock, held, lock_path, take_lock
from .outputs import check_writable, file_kind
from .transport import COLUMN_UNITS as _TRANSPORT_UNITS

_CHUNK_ROWS = 1024
_JSON_KEYS = "__json__"
# Persistent free-space tracking lets a later commit reuse the space of the checkpoint it deletes;
# without it each reopen-delete-rewrite cycle leaks a little.
_FILE_SPACE = dict(fs_strategy="fsm", fs_persist=True, fs_threshold=1)


# What a commit may add to the file beyond its payload (the arrays, whole chunks of the
# timeseries columns, the attributes' text): HDF5's object headers, B-tree nodes and heaps, per
# new snapshot (2.2 kB measured), per checkpoint entry or column, and once per commit (25 kB
# measured for a first commit). Bounds, not estimates, so that HDF5 never writes past the space
# a commit reserves (core/durable.py); tests/test_storage_faults.py measures commits of many
# shapes against them.
SNAPSHOT_OVERHEAD_BYTES = 4096
ENTRY_OVERHEAD_BYTES = 1024
COMMIT_SLACK_BYTES = 256 * 1024


# --- what the file's contents mean ----------------------------------------------------------
# Every dataset carries attributes ``units`` (a string in Hill units; "" for a dimensionless
# number or a count) and ``description`` (one line), so that a file read without ringbox (h5py,
# h5dump, xarray) says what it holds.

#: the root's ``units_system`` attribute
UNITS_SYSTEM = ("Hill units: lengths in r_h (the mutual Hill radius of two of the largest "
                "particles), times in 1/Omega (one orbit is 2 pi = 6.283185307179586), "
                "G = 1, masses in r_h^3 Omega^2 / G (an equal particle's is 1.5), velocities "
                "in r_h Omega in the frame rotating with the ring")
#: the root's ``description`` attribute
FILE_DESCRIPTION = ("A ringbox run: a shearing-box N-body simulation of a patch of planetary "
                    "ring (/timeseries: a row per sample; /snapshots: the particles at times; "
                    "/checkpoint: the state a resume continues from; config: the run's "
                    "parameters as JSON)")
#: the ``orbit`` attribute of the ``t`` column: one orbit in its units, 1/Omega
ORBIT = units.T_ORBIT

#: The timeseries columns: name -> (units, description). The one table of what each column
#: means: the writer stores it with the column, ``Timeseries`` falls back on it for files
#: written before the attributes existed. A sample's rms velocities are peculiar (vy + 1.5
#: Omega x); the tallies (n_collisions, max_overlap, mean_epsilon, the transport columns but
#: nu_trans, nu_grav) are over the interval since the previous sample.
TIMESERIES_COLUMNS: dict[str, tuple[str, str]] = {
    "t": ("1/Omega", "time of the sample (one orbit is 2 pi: attribute orbit)"),
    "vx_rms": ("r_h Omega", "radial velocity dispersion <vx^2>^1/2, number-weighted"),
    "vy_rms": ("r_h Omega", "azimuthal velocity dispersion <(vy + 1.5 Omega x)^2>^1/2, "
               "number-weighted"),
    "vz_rms": ("r_h Omega", "vertical velocity dispersion <vz^2>^1/2, number-weighted"),
    "dt": ("1/Omega", "the last step the integrator's criteria chose (before a cadence time "
           "shortened it)"),
    "n_collisions": ("", "impacts since the previous sample"),
    "max_overlap": ("", "deepest overlap since the previous sample, as a fraction of the "
                    "pair's contact distance (2 r_p for equal spheres)"),
    "n_steps": ("", "integration steps since the run's start"),
    "mean_epsilon": ("", "mean coefficient of restitution of the impacts since the previous "
                     "sample (NaN without impacts)"),
    "vx_rms_m": ("r_h Omega", "radial velocity dispersion, mass-weighted "
                 "(sum m vx^2 / sum m)^1/2"),
    "vy_rms_m": ("r_h Omega", "azimuthal velocity dispersion, mass-weighted"),
    "vz_rms_m": ("r_h Omega", "vertical velocity dispersion, mass-weighted"),
    # core/transport.py: its units are the module's own COLUMN_UNITS
    **{name: (_TRANSPORT_UNITS[name], text) for name, text in (
        ("nu_trans", "translational viscosity sum m u_x u_y / (1.5 Omega M) at the sample"),
        ("nu_coll", "collisional viscosity: the impacts' (r_i - r_j)_x J_y / (1.5 Omega M) "
         "per unit time since the previous sample"),
        ("nu_grav", "gravitational viscosity: the pairs' (r_i - r_j)_x F_y / (1.5 Omega M) "
         "at the sample"),
        ("nu_total", "kinematic viscosity nu_trans + nu_coll + nu_grav"),
        ("heating", "viscous heating (1.5 Omega)^2 nu_total per unit mass"),
        ("dissipation", "kinetic energy lost in impacts per unit mass and time since the "
         "previous sample"),
        ("overlap_work", "energy that overlap removal added per unit mass and time since the "
         "previous sample"),
    )},
}
_UNKNOWN = ("unknown", "not described by this version of ringbox")

#: the snapshots' datasets: name -> (units, description)
SNAPSHOT_FIELDS: dict[str, tuple[str, str]] = {
    "pos": ("r_h", "positions (x radial, y azimuthal, z vertical) in the box, (N, 3)"),
    "vel": ("r_h Omega", "full rotating-frame velocities (shear vy = -1.5 Omega x included), "
            "(N, 3)"),
    "id": ("", "particle ids, the rows of /particles, (N,)"),
}
#: the checkpoint's arrays: name -> (units, description)
CHECKPOINT_FIELDS: dict[str, tuple[str, str]] = {
    "pos": SNAPSHOT_FIELDS["pos"],
    "vel": SNAPSHOT_FIELDS["vel"],
    "g": ("r_h Omega^2", "self-gravity acceleration at the checkpoint, (N, 3)"),
    "jg": ("r_h Omega^3", "time derivative (jerk) of the self-gravity acceleration, (N, 3)"),
    "id": SNAPSHOT_FIELDS["id"],
    "radius": ("r_h", "particle radii in the checkpoint's order, (N,)"),
    "mass": ("r_h^3 Omega^2 / G", "particle masses in the checkpoint's order, (N,)"),
    "a2": ("r_h Omega^4", "second time derivative of the full acceleration (Hermite with "
           "Aarseth's step criterion), (N, 3)"),
    "a3": ("r_h Omega^5", "third time derivative of the full acceleration (Hermite with "
           "Aarseth's step criterion), (N, 3)"),
}
_GROUP_DESCRIPTIONS = {
    "timeseries": "a row per sample: equal-length columns with t (1/Omega) as their dimension",
    "snapshots": "the particles at times: groups named by their index in time order, "
                 "attribute t (1/Omega)",
    "particles": "each particle's radius and mass, fixed for the run (a size distribution)",
}  # not the checkpoint's: its group attributes are its entries


def _describe(ds: h5py.Dataset, meaning: tuple[str, str], *, fixed: bool = False) -> None:
    """Units and description on ``ds``, where it lacks them (a file older than them).

    ``fixed``: as strings of fixed length, which live in the dataset's header and go with it
    (h5py reads them as bytes). The default, a variable-length string (read as str), lives in
    the file's global heap, which a reopened file does not reuse: the checkpoint's datasets,
    rewritten at every commit, would leak about 4 kB each time."""
    for key, value in zip(("units", "description"), meaning, strict=True):
        if key in ds.attrs:
            continue
        if fixed:
            data = value.encode()
            ds.attrs.create(key, data, dtype=h5py.string_dtype("utf-8", max(len(data), 1)))
        else:
            ds.attrs[key] = value


def describe_timeseries(ts: h5py.Group) -> None:
    """Every column of the /timeseries group ``ts`` described (``TIMESERIES_COLUMNS``) and
    attached to ``t`` as its HDF5 dimension scale, so that netCDF readers
    (``xarray.open_dataset(path, group="timeseries", engine="h5netcdf")``) see t as the
    coordinate. Idempotent; it upgrades a file written before the scales. RunWriter calls it on
    every commit with rows; a tool that writes a timeseries group of its own (core/carry.py)
    calls it too, after copying the columns without ``SCALE_ATTRS``: those are references
    into the file they were made in."""
    for key, value in (("description", _GROUP_DESCRIPTIONS["timeseries"]),
                       ("units_system", UNITS_SYSTEM)):
        if key not in ts.attrs:  # what xarray shows as the Dataset's attributes
            ts.attrs[key] = value
    for name, ds in ts.items():
        _describe(ds, TIMESERIES_COLUMNS.get(name, _UNKNOWN))
    t = ts.get("t")
    if not isinstance(t, h5py.Dataset):
        return
    if "orbit" not in t.attrs:
        t.attrs["orbit"] = ORBIT
    columns = [ds for name, ds in ts.items() if name != "t"]
    attached = [_attached(ds, t) for ds in columns]
    if not t.is_scale or None in attached:
        # never made (an older file), or copied from another file with the attributes whose
        # references point into that one (HDF5 cannot follow them): made again here
        for ds in (t, *columns):
            for key in SCALE_ATTRS & set(ds.attrs):
                del ds.attrs[key]
        t.make_scale("t")
        attached = [False] * len(columns)
    for ds, done in zip(columns, attached, strict=True):
        if not done:
            ds.dims[0].attach_scale(t)


def _attached(ds: h5py.Dataset, t: h5py.Dataset) -> bool | None:
    """Whether ``ds`` has ``t`` as its dimension scale; None when its scale attribute is broken
    (references that do not resolve in this file)."""
    try:
        return bool(h5py.h5ds.is_attached(ds.id, t.id, 0))
    except (ValueError, RuntimeError, KeyError):
        return None


#: the attributes HDF5 dimension scales keep (references into their own file): not to be copied
SCALE_ATTRS = frozenset({"CLASS", "NAME", "REFERENCE_LIST", "DIMENSION_LIST"})


def _tmp_path(path: Path) -> Path:
    return path.with_name(path.name + ".tmp")


def _json_default(obj):
    if isinstance(obj, np.generic | np.ndarray):
        return obj.tolist()
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    raise TypeError(f"cannot store {type(obj).__name__} in the run file's JSON: {obj!r}")


def _plain(value):
    """An attribute value as the Python type it was written from."""
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, bytes):  # a fixed-length string (_describe)
        return value.decode()
    return value


def _provenance() -> dict:
    from ringbox import __version__  # at call time, so importing ringbox can import this module

    try:
        import numba

        numba_version, threads = numba.__version__, numba.get_num_threads()
    except ImportError:
        numba_version, threads = "not installed", 1
    return {
        "ringbox_version": __version__,
        "numpy_version": np.__version__,
        "numba_version": numba_version,
        "h5py_version": h5py.__version__,
        "threads": threads,
        "start_time": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
        "hostname": socket.gethostname(),
        "python_version": platform.python_version(),
    }


def _side_files(path: Path) -> tuple[Path, ...]:
    """The files a run file at path comes with: its commit's temporary and its lock."""
    return _tmp_path(path), lock_path(path)


def default_output_path(directory=".", prefix: str = "ringbox") -> Path:
    """``PREFIX-YYYYmmdd-HHMMSS.h5`` in local time, with ``-2``, ``-3``... when the name is taken.

    A name is taken when the file, its commit's temporary, its lock (a writer may be creating it
    this very second) or its picture (``.png``) exists. Two processes choosing a name in the same
    instant may still pick the same one; the second then gets ``RunFileBusy`` or
    ``FileExistsError`` from ``RunWriter.create``.
    """
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    directory = Path(directory)
    path = directory / f"{prefix}-{stamp}.h5"
    k = 2
    while any(p.exists() for p in (path, *_side_files(path), path.with_suffix(".png"))):
        path = directory / f"{prefix}-{stamp}-{k}.h5"
        k += 1
    return path


# --- errors ---------------------------------------------------------------------------------


# RunFileBusy, a second writer's error, is the lock's (core/filelock.py).


class RunFileError(ConfigError):
    """A file that cannot be read as a run file (not HDF5, truncated, damaged, not ringbox's):
    the message is one sentence."""


class RunFileWriteError(OSError):
    """A commit could not be written (a full disk, an I/O error). The run file is as it was at
    its last commit (or, with ``committed``, at this one, whose durability is not certain); the
    commit's temporary is removed. ``errno`` and ``strerror`` are the cause's."""

    def __init__(self, path, cause: OSError, committed: bool = False):
        super().__init__(cause.errno, cause.strerror or str(cause), str(path))
        self.path = Path(path)
        self.committed = committed

    def __str__(self) -> str:
        reason = (self.strerror or "an I/O error").rstrip(".")
        if self.committed:
            return (f"The run file '{self.path}' was written but its directory could not be "
                    f"synced ({reason}); the file is whole.")
        return (f"Cannot write the run file '{self.path}' ({reason}); it is left as it was at its "
                "last commit.")


# --- the output path ------------------------------------------------------------------------


def check_output(path, *, force: bool = False) -> Path:
    """Before any work: ``path`` if a new run file can be written there, else ConfigError (one
    sentence: a directory, a missing directory, a name too long, a read-only or pseudo file
    system, a directory in the way of PATH.tmp or its lock), ``RunFileBusy`` (another writer
    holds it) or FileExistsError (it exists and ``force`` is false). Leaves nothing behind."""
    path = Path(path)
    _check_names(path)
    if held(path) is None:  # this process's own writer may replace it
        lock = WriterLock(path).acquire(path)  # a real attempt to make a file beside it
        lock.release()
    if file_kind(path, "run file") and not force:
        raise FileExistsError(f"{path} exists; pass force=True to replace it")
    check_writable(_tmp_path(path), "run file's temporary")
    return path


def _check_names(path: Path) -> None:
    check_kind = file_kind(path, "run file")
    if check_kind == "dir":
        raise ConfigError(f"The run file '{path}' is a directory; give a file name.")
    if check_kind == "other":
        raise ConfigError(f"The run file '{path}' is not a regular file; give a file name.")
    parent = file_kind(path.parent, "run file")
    if parent != "dir":
        raise ConfigError(f"The directory of the run file '{path}' does not exist.")
    for side in _side_files(path):
        if file_kind(side, "run file") not in (None, "file"):
            raise ConfigError(f"'{side}' is in the way of the run file '{path}': ringbox needs "
                              "that name for its commits; move it away.")


# --- the writer -----------------------------------------------------------------------------


class RunWriter:
    """Appends to a run file by atomic whole-file commits (see the module docstring).

    It owns the file from ``create`` / ``reopen`` until ``close`` (or its garbage collection, or
    the process's end): use it as a context manager, or call ``close``, to let another writer
    in sooner. A commit after ``close`` takes the file back, if it is still the one this writer
    last wrote.
    """

    def __init__(self, path, columns: dict[str, np.dtype], next_snapshot: int,
                 lock: WriterLock | None = None):
        self.path = Path(path)
        self._columns = columns  # name -> dtype, fixed by the first row ever written
        self._next_snapshot = next_snapshot
        self._rows: list[dict] = []
        self._snapshots: list[tuple[float, np.ndarray, np.ndarray, np.ndarray]] = []
        self._drop_after: float | None = None
        self._config: dict | None = None
        self._lock = lock
        if lock is not None:
            lock.owner = weakref.ref(self)
        self._identity = durable.identity(self.path)

    @classmethod
    def create(
        cls, path, config: dict, *, force: bool = False, extra_attrs: dict | None = None,
        particles: dict | None = None
    ) -> RunWriter:
        """A new run file; ``particles``: {"id", "radius", "mass"} arrays (N,), the /particles
        group of a run with a size distribution."""
        path = Path(path)
        _check_names(path)
        lock, fresh = take_lock(path)
        try:
            if file_kind(path, "run file") and not force:
                raise FileExistsError(f"{path} exists; pass force=True to replace it")
            attrs = {"config": json.dumps(config, default=_json_default),
                     "description": FILE_DESCRIPTION, "units_system": UNITS_SYSTEM,
                     **_provenance()}
            attrs.update(extra_attrs or {})
            # Built in memory, written with plain writes: HDF5 never meets a full disk.
            image = io.BytesIO()
            with h5py.File(image, "w", **_FILE_SPACE) as f:
                f.attrs.update(attrs)
                for name in ("timeseries", "snapshots", "checkpoint"):
                    f.create_group(name, track_order=True)
                if particles is not None:
                    _write_particles(f.create_group("particles"), particles)
                for name, text in _GROUP_DESCRIPTIONS.items():
                    if name in f:
                        f[name].attrs["description"] = text
                describe_timeseries(f["timeseries"])
            write_image(path, image)
        except BaseException:
            if fresh:
                drop_lock(path, lock)
            raise
        return cls(path, {}, 0, lock)

    @classmethod
    def reopen(cls, path) -> RunWriter:
        path = Path(path)
        lock, fresh = take_lock(path)
        try:
            run = Run(path)
        except BaseException:
            if fresh:
                drop_lock(path, lock)
            raise
        columns = {name: col.dtype for name, col in run.timeseries.items()}
        next_snapshot = max((int(n) for n in run._snapshot_names), default=-1) + 1
        return cls(path, columns, next_snapshot, lock)

    # --- ownership ------------------------------------------------------------------------

    def _owns(self) -> bool:
        lock = self._lock
        return (lock is not None and lock.fd is not None and lock.owner is not None
                and lock.owner() is self and held(self.path) is lock)

    def close(self) -> None:
        """Let the file go (the lock; the buffer is kept). Idempotent."""
        lock, self._lock = self._lock, None
        if lock is not None and lock.owner is not None and lock.owner() is self:
            drop_lock(self.path, lock)

    def __enter__(self) -> RunWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:  # noqa: BLE001 - at interpreter shutdown modules may be gone
            pass

    def _hold(self) -> None:
        """Make sure this writer owns its file and that the file is the one it last wrote."""
        if not self._owns():
            if self._lock is not None or held(self.path) is not None:
                raise RunFileBusy(f"Another writer of '{self.path}' was opened in this process; "
                                  "this one can no longer commit to it.")
            lock, _ = take_lock(self.path)
            self._lock = lock
            lock.owner = weakref.ref(self)
        if durable.identity(self.path) != self._identity:
            self.close()
            raise RunFileBusy(f"'{self.path}' changed since this writer last wrote it (another "
                              "writer?); reopen it to go on.")

    # --- the buffer -----------------------------------------------------------------------

    def append_sample(self, row: dict[str, float | int]) -> None:
        if not self._columns:
            self._columns = {k: np.asarray(v).dtype for k, v in row.items()}
        new = [k for k in row if k not in self._columns]
        if new and self._columns.keys() <= row.keys() and all(
                np.asarray(row[k]).dtype.kind == "f" for k in new):
            # a file written before these float columns existed (resumed by a newer ringbox):
            # they are added, NaN in its earlier rows (_write_rows)
            self._columns.update({k: np.asarray(row[k]).dtype for k in new})
        if row.keys() != self._columns.keys():
            raise ValueError(
                f"timeseries row has columns {sorted(row)}, expected {sorted(self._columns)}"
            )
        for name, value in row.items():
            # A column's dtype is fixed by its first value: refuse, rather than truncate, a float
            # arriving in a column that started as an int.
            if not np.can_cast(np.asarray(value).dtype, self._columns[name], "same_kind"):
                raise TypeError(
                    f"timeseries column {name!r} is {self._columns[name]} (fixed by its first "
                    f"row); got {value!r}"
                )
        self._rows.append(dict(row))

    def add_snapshot(self, t: float, pos, vel, ids) -> None:
        # Copies: the caller goes on to change its arrays in place before the commit.
        pos = np.array(pos, dtype=np.float64)
        vel = np.array(vel, dtype=np.float64)
        ids = np.array(ids, dtype=np.int64)
        n = len(ids)
        if pos.shape != (n, 3) or vel.shape != (n, 3) or ids.shape != (n,):
            raise ValueError(
                f"snapshot shapes pos {pos.shape}, vel {vel.shape}, id {ids.shape} do not match"
            )
        self._snapshots.append((float(t), pos, vel, ids))

    def drop_after(self, t: float) -> None:
        """On the next commit, drop the file's timeseries rows and snapshots later than t.

        Rows and snapshots already buffered and later than t are dropped now; those added after
        this call are kept.
        """
        t = float(t)
        self._drop_after = t if self._drop_after is None else min(t, self._drop_after)
        self._rows = [r for r in self._rows if r["t"] <= t]
        self._snapshots = [s for s in self._snapshots if s[0] <= t]

    def set_config(self, config: dict) -> None:
        """Replace the root ``config`` attribute on the next commit (resume with a new end)."""
        self._config = config

    def commit_bound(self, checkpoint: dict | None = None) -> int:
        """Bytes a commit of the buffer (and ``checkpoint``) may add to the file, at most: its
        payload (new arrays, whole chunks of the timeseries columns, attributes) plus HDF5's
        overheads (``SNAPSHOT_OVERHEAD_BYTES``, ``ENTRY_OVERHEAD_BYTES``, ``COMMIT_SLACK_BYTES``).
        A commit reserves the file's size plus this much before it copies anything."""
        size = COMMIT_SLACK_BYTES
        if self._rows:
            chunks = len(self._rows) // _CHUNK_ROWS + 2  # a partial chunk at each end
            size += sum(chunks * _CHUNK_ROWS * np.dtype(dt).itemsize + ENTRY_OVERHEAD_BYTES
                        for dt in self._columns.values())
        for _, pos, vel, ids in self._snapshots:
            size += pos.nbytes + vel.nbytes + ids.nbytes + SNAPSHOT_OVERHEAD_BYTES
        for value in (checkpoint or {}).values():
            size += ENTRY_OVERHEAD_BYTES + (value.nbytes if isinstance(value, np.ndarray)
                                            else len(json.dumps(value, default=_json_default)))
        if self._config is not None:
            size += len(json.dumps(self._config, default=_json_default))
        return size

    def commit(self, checkpoint: dict | None = None) -> None:
        """Write the buffer (and replace the checkpoint, if one is given) atomically.

        With ``checkpoint=None`` the file's checkpoint is left as it was. A failure to write
        (a full disk) raises ``RunFileWriteError`` with the file as it was and the buffer kept,
        so the commit can be retried; ``RunFileBusy`` if another writer has the file.
        """
        pending = (self._rows or self._snapshots or self._drop_after is not None
                   or self._config is not None)
        if checkpoint is None and not pending:
            return  # nothing would change: spare the copy
        if checkpoint is not None:
            _check_checkpoint(checkpoint)
        self._hold()
        tmp = _tmp_path(self.path)
        next_snapshot = self._next_snapshot
        try:
            size = os.path.getsize(self.path) + self.commit_bound(checkpoint)
            durable.copy_reserved(self.path, tmp, size)
            with h5py.File(tmp, "r+") as f:
                self._edit(f, checkpoint)
            durable.fsync_path(tmp)
            os.replace(tmp, self.path)
        except BaseException as e:
            # PATH is untouched and the buffer kept, so the commit can simply be retried.
            self._next_snapshot = next_snapshot
            durable.remove(tmp)
            if isinstance(e, OSError):
                # The run stops here: let the file go, so that a resume elsewhere (once there
                # is room) is not refused while this writer lingers; a retry takes it back.
                self.close()
                raise RunFileWriteError(self.path, e) from e
            raise
        self._rows.clear()
        self._snapshots.clear()
        self._drop_after = None
        self._config = None
        self._identity = durable.identity(self.path)
        try:  # after the clear: PATH holds the data
            durable.fsync_path(self.path.parent, directory=True)
        except OSError as e:
            self.close()
            raise RunFileWriteError(self.path, e, committed=True) from e

    def _edit(self, f: h5py.File, checkpoint: dict | None) -> None:
        """The commit's changes to the copy open in f."""
        # Delete before writing, so the new data reuses the freed space.
        if checkpoint is not None:
            del f["checkpoint"]
        if self._drop_after is not None:
            self._truncate(f, self._drop_after)
        if checkpoint is not None:
            _write_checkpoint(f.create_group("checkpoint"), checkpoint)
        if self._config is not None:
            f.attrs["config"] = json.dumps(self._config, default=_json_default)
        self._write_rows(f["timeseries"])
        self._write_snapshots(f["snapshots"])

    def _truncate(self, f: h5py.File, t_cut: float) -> None:
        ts = f["timeseries"]
        if len(ts):
            keep = ts["t"][...] <= t_cut
            if not keep.all():
                for ds in ts.values():
                    kept = ds[...][keep]
                    ds.resize((kept.size,))
                    ds[...] = kept
        snaps = f["snapshots"]
        for name in [n for n in snaps if snaps[n].attrs["t"] > t_cut]:
            del snaps[name]
        self._next_snapshot = max((int(n) for n in snaps), default=-1) + 1

    def _write_rows(self, ts: h5py.Group) -> None:
        if not self._rows:
            return
        n_old = max((ds.shape[0] for ds in ts.values()), default=0)  # rows before these
        for name, dtype in self._columns.items():
            values = np.array([r[name] for r in self._rows], dtype=dtype)
            if name not in ts:
                # a column new to this file: NaN in the rows it already holds
                ts.create_dataset(
                    name, shape=(n_old,), maxshape=(None,), chunks=(_CHUNK_ROWS,), dtype=dtype,
                    fillvalue=np.nan if np.dtype(dtype).kind == "f" else 0,
                )
            ds = ts[name]
            n = ds.shape[0]
            ds.resize((n + values.size,))
            ds[n:] = values
        describe_timeseries(ts)

    def _write_snapshots(self, snaps: h5py.Group) -> None:
        for t, pos, vel, ids in self._snapshots:
            g = snaps.create_group(f"{self._next_snapshot:06d}")
            g.attrs["t"] = t
            g.attrs["t_units"] = "1/Omega"
            for name, data in (("pos", pos), ("vel", vel), ("id", ids)):
                g[name] = data
                _describe(g[name], SNAPSHOT_FIELDS[name])
            self._next_snapshot += 1


# the /particles group's datasets: name -> (dtype, units, description)
_PARTICLE_FIELDS = {
    "id": (np.int64, "", "particle ids, the ids of the snapshots and the checkpoint"),
    "radius": (np.float64, "r_h", "particle radii (the largest is r_p = 1 / (2 rh_ratio))"),
    "mass": (np.float64, "r_h^3 Omega^2 / G", "particle masses, 1.5 (radius / r_p)^3"),
}


def _write_particles(g: h5py.Group, particles: dict) -> None:
    for name, (dtype, unit, text) in _PARTICLE_FIELDS.items():
        g.create_dataset(name, data=np.asarray(particles[name], dtype=dtype))
        _describe(g[name], (unit, text))


def write_image(path: Path, image: io.BytesIO) -> None:
    """Write a whole HDF5 file built in memory to ``path``: plain writes to ``PATH.tmp``
    (HDF5 never meets a full disk), fsynced and renamed over ``path``; RunFileWriteError (the
    tmp removed) when that fails. The caller holds the writer lock."""
    tmp = _tmp_path(path)
    try:
        durable.write_new(tmp, image.getbuffer())
        durable.publish(tmp, path)
    except OSError as e:
        durable.remove(tmp)
        raise RunFileWriteError(path, e) from e


def _check_checkpoint(checkpoint: dict) -> None:
    allowed = (np.ndarray, np.generic, int, float, str, bool, dict, list, tuple)
    for key, value in checkpoint.items():
        if not isinstance(value, allowed):
            raise TypeError(f"checkpoint value {key!r} has unsupported type {type(value).__name__}")
        if key == _JSON_KEYS:
            raise ValueError(f"{_JSON_KEYS!r} is reserved in the checkpoint")


def _write_checkpoint(g: h5py.Group, checkpoint: dict) -> None:
    json_keys = []
    for key, value in checkpoint.items():
        if isinstance(value, np.ndarray):
            g[key] = value
            _describe(g[key], CHECKPOINT_FIELDS.get(key, _UNKNOWN), fixed=True)
        elif isinstance(value, dict | list | tuple):
            # e.g. a numpy Generator's state, whose 128-bit integers fit no HDF5 type
            g.attrs[key] = json.dumps(value, default=_json_default)
            json_keys.append(key)
        else:
            g.attrs[key] = value
    if json_keys:
        g.attrs[_JSON_KEYS] = json_keys


def _read_checkpoint(g: h5py.Group, where: str = "the run file") -> dict:
    json_keys = {_plain(k) for k in np.atleast_1d(g.attrs.get(_JSON_KEYS, []))}
    out = {}
    for key, value in g.attrs.items():
        if key != _JSON_KEYS:
            try:
                out[key] = json.loads(value) if key in json_keys else _plain(value)
            except (TypeError, ValueError):
                raise RunFileError(f"The checkpoint attribute '{key}' of {where} is not JSON; "
                                   "the file is damaged.") from None
    for key, ds in g.items():
        if not isinstance(ds, h5py.Dataset):
            raise RunFileError(f"The checkpoint of {where} holds a group '{key}' where a "
                               "dataset belongs; the file is damaged.")
        out[key] = ds[...]
    return out


def _read_particles(g, where: str) -> dict | None:
    """The /particles group as arrays, with ``row_of_id`` (id -> row, -1 where absent); None
    when there is none (equal spheres)."""
    if g is None:
        return None
    try:
        out = {name: g[name][...] for name in _PARTICLE_FIELDS}
    except (KeyError, TypeError):
        raise RunFileError(f"The /particles group of {where} lacks one of "
                           f"{', '.join(_PARTICLE_FIELDS)}; the file is damaged.") from None
    ids = out["id"]
    n = len(ids)
    if (any(out[k].shape != (n,) for k in _PARTICLE_FIELDS) or (n and ids.min() < 0)
            or not (np.isfinite(out["radius"]).all() and np.isfinite(out["mass"]).all())):
        raise RunFileError(f"The /particles group of {where} holds arrays of unequal shapes, "
                           "negative ids or non-finite values; the file is damaged.")
    row_of_id = np.full(int(ids.max()) + 1 if n else 0, -1, dtype=np.int64)
    row_of_id[ids] = np.arange(n)
    out["row_of_id"] = row_of_id
    return out


def _snapshot_time(snaps: h5py.Group, name: str, where: str) -> float:
    """Snapshot ``name``'s time, after checking that it holds pos, vel and id of one N."""
    g = snaps[name]
    if not name.isdigit() or not isinstance(g, h5py.Group):
        raise RunFileError(f"'{name}' in the snapshots of {where} is not a snapshot; the file "
                           "is damaged.")
    missing = [k for k in ("pos", "vel", "id") if not isinstance(g.get(k), h5py.Dataset)]
    missing += [] if "t" in g.attrs else ["its time t"]
    if missing:
        raise RunFileError(f"Snapshot {name} of {where} lacks {', '.join(missing)}; the file "
                           "is damaged.")
    shape = g["id"].shape
    if len(shape) != 1 or g["pos"].shape != (*shape, 3) or g["vel"].shape != (*shape, 3):
        raise RunFileError(f"Snapshot {name} of {where} holds arrays of unequal shapes (pos "
                           f"{g['pos'].shape}, vel {g['vel'].shape}, id {shape}); the file is "
                           "damaged.")
    t = _plain(g.attrs["t"])
    if isinstance(t, bool) or not isinstance(t, int | float) or not math.isfinite(t):
        raise RunFileError(f"Snapshot {name} of {where} has the time {t!r}; the file is "
                           "damaged.")
    return float(t)


def _json_kind(value) -> str:
    kinds = {list: "a list", str: "a string", bool: "a boolean", int: "a number",
             float: "a number", type(None): "null"}
    return kinds.get(type(value), type(value).__name__)


def _h5_reason(e: BaseException) -> str:
    """An h5py or Python error as a clause of one line."""
    text = " ".join(str(e).split()) or type(e).__name__
    if "file signature not found" in text:
        return "it is not an HDF5 file"
    if "truncated file" in text:
        return "it is truncated (a copy cut short?)"
    if isinstance(e, KeyError):
        return f"it lacks {text}"
    return text[0].lower() + text[1:]


class Snapshot(NamedTuple):
    t: float
    pos: np.ndarray
    vel: np.ndarray
    id: np.ndarray
    # with a size distribution, each particle's radius (r_h) and mass (Hill units), in the
    # snapshot's order; None for equal spheres (radius r_p, mass 3/2)
    radius: np.ndarray | None = None
    mass: np.ndarray | None = None


class Timeseries(Mapping):
    """Column name -> 1-D array, also by attribute (``series.vx_rms``); len() counts columns.

    ``t`` is in 1/Omega (``t / ORBIT`` in orbits); ``units`` and ``descriptions`` map each column
    to its units (Hill units, "" when dimensionless) and meaning, as the file stores them or,
    for a file older than those attributes, as ``TIMESERIES_COLUMNS`` has them.
    ``to_dataframe()`` and ``to_xarray()`` hand the table to pandas and xarray.
    """

    def __init__(self, columns: dict[str, np.ndarray],
                 meta: Mapping[str, tuple[str, str]] | None = None):
        self._columns = columns
        meta = dict(meta or {})
        self._meta = {name: meta.get(name) or TIMESERIES_COLUMNS.get(name, _UNKNOWN)
                      for name in columns}

    def __getitem__(self, name: str) -> np.ndarray:
        return self._columns[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._columns)

    def __len__(self) -> int:
        return len(self._columns)

    def __getattr__(self, name: str) -> np.ndarray:
        try:
            return self.__dict__["_columns"][name]
        except KeyError:
            raise AttributeError(f"timeseries has no column {name!r}") from None

    def __dir__(self):
        return [*super().__dir__(), *self._columns]

    @property
    def n_rows(self) -> int:
        return len(next(iter(self._columns.values()))) if self._columns else 0

    @property
    def units(self) -> dict[str, str]:
        """Column -> its units ("1/Omega", "r_h Omega", ...; "" for a dimensionless one)."""
        return {name: m[0] for name, m in self._meta.items()}

    @property
    def descriptions(self) -> dict[str, str]:
        """Column -> what it holds, in one line."""
        return {name: m[1] for name, m in self._meta.items()}

    def _t(self, what: str) -> np.ndarray:
        if "t" not in self._columns:
            raise ValueError(f"The timeseries has no t column to index {what} by.")
        return self._columns["t"]

    def to_dataframe(self):
        """The timeseries as a ``pandas.DataFrame``: index ``t`` (1/Omega), a column for each
        other column (copies); ``df.attrs["units"]`` and ``df.attrs["description"]`` map every
        column and ``t`` to its units and meaning, ``df.attrs["orbit"]`` is one orbit in t's
        units (2 pi), so ``df.index / df.attrs["orbit"]`` is the time in orbits.

        Needs pandas (``pip install pandas``); ValueError without a t column.
        """
        try:
            import pandas as pd
        except ImportError:
            raise ImportError("Timeseries.to_dataframe needs pandas: pip install pandas") \
                from None
        t = self._t("a DataFrame")
        df = pd.DataFrame({name: np.array(col) for name, col in self._columns.items()
                           if name != "t"}, index=pd.Index(np.array(t), name="t"))
        df.attrs["units"] = self.units
        df.attrs["description"] = self.descriptions
        df.attrs["orbit"] = ORBIT
        return df

    def to_xarray(self):
        """The timeseries as an ``xarray.Dataset``: coordinate (and dimension) ``t`` (1/Omega,
        attribute ``orbit`` = 2 pi, so ``ds.t / ds.t.orbit`` is the time in orbits) and a
        variable for each other column (copies), each with attributes ``units`` and
        ``description``; the Dataset's attribute ``units_system`` says what the units are. The
        same Dataset as ``xarray.open_dataset(path, group="timeseries", engine="h5netcdf")`` of
        a file this version wrote, and also for older files.

        Needs xarray (``pip install xarray``); ValueError without a t column.
        """
        try:
            import xarray as xr
        except ImportError:
            raise ImportError("Timeseries.to_xarray needs xarray: pip install xarray") from None
        t = self._t("a Dataset")
        attrs = {name: {"units": u, "description": d} for name, (u, d) in self._meta.items()}
        coords = {"t": ("t", np.array(t), {**attrs["t"], "orbit": ORBIT})}
        data = {name: ("t", np.array(col), attrs[name]) for name, col in self._columns.items()
                if name != "t"}
        return xr.Dataset(data, coords=coords,
                          attrs={"description": _GROUP_DESCRIPTIONS["timeseries"],
                                 "units_system": UNITS_SYSTEM})

    def __repr__(self) -> str:
        return f"Timeseries({self.n_rows} rows: {', '.join(self._columns)})"


class Run:
    """A run file, read-only and never held open.

    Attributes, timeseries, snapshot times and checkpoint are read at once; snapshot arrays are
    read on demand, each by opening and closing the file. ``run.timeseries.to_dataframe()`` and
    ``run.timeseries.to_xarray()`` give the timeseries to pandas and xarray, with its units.
    """

    def __init__(self, path):
        self.path = Path(path)
        try:
            f = h5py.File(self.path, "r")
        except FileNotFoundError:
            raise RunFileError(f"The run file '{self.path}' does not exist.") from None
        except OSError as e:
            raise RunFileError(f"Cannot read '{self.path}' as a run file: {_h5_reason(e)}.") \
                from None
        with f:
            try:
                self._read(f)
            except RunFileError:
                raise
            except (OSError, KeyError, ValueError, TypeError, RuntimeError) as e:
                raise RunFileError(f"Cannot read '{self.path}' as a run file: "
                                   f"{_h5_reason(e)}.") from None

    def _read(self, f: h5py.File) -> None:
        """Everything but the snapshots' arrays, checked for the damage that would otherwise
        surface as a traceback in whatever reads it next."""
        where = f"'{self.path}'"
        attrs = {k: _plain(v) for k, v in f.attrs.items()}
        if "config" not in attrs:
            raise RunFileError(f"{where} is not a ringbox run file: it has no config attribute.")
        try:
            config = json.loads(attrs.pop("config"))
        except (TypeError, ValueError):
            raise RunFileError(f"The config attribute of {where} is not JSON; the file is "
                               "damaged.") from None
        if not isinstance(config, dict):
            raise RunFileError(f"The config attribute of {where} is not a JSON object but "
                               f"{_json_kind(config)}; the file is damaged.")
        self.config: dict = config
        self.attrs: dict = attrs
        for name in ("timeseries", "snapshots"):
            if not isinstance(f.get(name), h5py.Group):
                raise RunFileError(f"{where} is not a whole ringbox run file: it has no "
                                   f"'{name}' group.")
        columns, meta = {}, {}
        for name, ds in f["timeseries"].items():
            if not isinstance(ds, h5py.Dataset) or ds.ndim != 1:
                raise RunFileError(f"The timeseries column '{name}' of {where} is not a 1-D "
                                   "dataset; the file is damaged.")
            columns[name] = ds[...]
            units_, text = (_plain(ds.attrs.get(k)) for k in ("units", "description"))
            if isinstance(units_, str) and isinstance(text, str) and units_ != _UNKNOWN[0]:
                meta[name] = (units_, text)
        lengths = {name: len(col) for name, col in columns.items()}
        if len(set(lengths.values())) > 1:
            shown = ", ".join(f"{k} {n}" for k, n in lengths.items())
            raise RunFileError(f"The timeseries columns of {where} have unequal lengths "
                               f"({shown}); the file is damaged.")
        self.timeseries = Timeseries(columns, meta)
        snaps = f["snapshots"]
        self._snapshot_names = sorted(snaps)
        times = []
        for name in self._snapshot_names:
            times.append(_snapshot_time(snaps, name, where))
        self.snapshot_times = np.array(times, dtype=np.float64)
        self.particles: dict | None = _read_particles(f.get("particles"), where)
        # Read with the timeseries, from the same version of the file, so the two agree.
        g = f.get("checkpoint")
        has_checkpoint = isinstance(g, h5py.Group) and (len(g) or len(g.attrs))
        self.checkpoint: dict | None = _read_checkpoint(g, where) if has_checkpoint else None

    def ring_config(self):
        """The run's configuration as a ``RingConfig`` (ConfigError if it is not one)."""
        from .config import ConfigError, RingConfig

        if not isinstance(self.config, dict):
            raise ConfigError(f"{self.path}'s config attribute is not an object.")
        # a file written before collision_checks existed was run with one check a step
        return RingConfig.from_dict({"collision_checks": 1, **self.config})

    def simulation(self, i: int = -1):
        """A new ``Simulation`` that starts from snapshot i (its particles, at its time), with
        the run's configuration; it writes a run file of its own when run. To continue this
        run bit for bit from its checkpoint, use ``Simulation.resume(path)`` instead."""
        from .simulation import Simulation

        snap = self.snapshot(i)
        sim = Simulation(self.ring_config(), pos=snap.pos, vel=snap.vel, t=snap.t,
                         radius=snap.radius)
        sim.state.ids = np.array(snap.id, dtype=np.int64)
        return sim

    @property
    def n_snapshots(self) -> int:
        return len(self._snapshot_names)

    def snapshot(self, i: int) -> Snapshot:
        name = self._snapshot_names[i]  # IndexError out of range; negative i counts from the end
        try:
            with h5py.File(self.path, "r") as f:
                g = f["snapshots"][name]
                snap = Snapshot(float(g.attrs["t"]), g["pos"][...], g["vel"][...], g["id"][...])
        except (OSError, KeyError) as e:
            raise RunFileError(f"Cannot read snapshot {name} of '{self.path}': "
                               f"{_h5_reason(e)}.") from None
        if self.particles is None:
            return snap
        at = self.particles["row_of_id"]
        ids = snap.id
        if ids.size and (ids.min() < 0 or ids.max() >= len(at) or (at[ids] < 0).any()):
            raise RunFileError(f"Snapshot {name} of '{self.path}' holds ids that its /particles "
                               "group does not; the file is damaged.")
        rows = at[ids]
        return snap._replace(radius=self.particles["radius"][rows],
                             mass=self.particles["mass"][rows])

    def iter_snapshots(self) -> Iterator[Snapshot]:
        for i in range(self.n_snapshots):
            yield self.snapshot(i)

    def __repr__(self) -> str:
        return (
            f"Run({str(self.path)!r}, {self.timeseries.n_rows} samples, "
            f"{self.n_snapshots} snapshots)"
        )


def open_run(path) -> Run:
    """The run file at ``path`` as a ``Run`` (RunFileError, one sentence, if it is not one)."""
    return Run(path)
