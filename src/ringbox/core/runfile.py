"""The HDF5 run file: one file per run, written only by whole-file atomic replacement.

Layout::

    /                 attrs: config (JSON of the resolved config), ringbox_version, numpy_version,
                      numba_version, h5py_version, threads, start_time (ISO), hostname,
                      python_version, and any extra attributes the caller gives
    /timeseries/NAME  equal-length 1-D datasets (resizable, chunked), one per column
    /snapshots/000012 pos (N, 3) f8, vel (N, 3) f8 (full rotating-frame velocities), id (N,) i8;
                      attr t (1/Omega); names are zero-padded indices in time order
    /checkpoint       the latest restartable state: arrays as datasets, scalars and strings as
                      attributes (dicts and lists as JSON strings, named in attr ``__json__``)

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
"""

from __future__ import annotations

import datetime
import json
import os
import platform
import shutil
import socket
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import NamedTuple

import h5py
import numpy as np

_CHUNK_ROWS = 1024
_JSON_KEYS = "__json__"
# Persistent free-space tracking lets a later commit reuse the space of the checkpoint it deletes;
# without it each reopen-delete-rewrite cycle leaks a little.
_FILE_SPACE = dict(fs_strategy="fsm", fs_persist=True, fs_threshold=1)


def _tmp_path(path: Path) -> Path:
    return path.with_name(path.name + ".tmp")


def _fsync_path(path: Path, directory: bool = False) -> None:
    if directory and os.name == "nt":
        return  # directories cannot be opened for fsync on Windows
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _publish(tmp: Path, path: Path) -> None:
    _fsync_path(tmp)
    os.replace(tmp, path)
    _fsync_path(path.parent, directory=True)


def _json_default(obj):
    if isinstance(obj, np.generic | np.ndarray):
        return obj.tolist()
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    raise TypeError(f"cannot store {type(obj).__name__} in the run file's JSON: {obj!r}")


def _plain(value):
    """An attribute value as the Python type it was written from."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, bytes):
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


def default_output_path(directory=".", prefix: str = "ringbox") -> Path:
    """``PREFIX-YYYYmmdd-HHMMSS.h5`` in local time, with ``-2``, ``-3``... when the name is taken.

    Only existing files count as taken: two processes choosing a name in the same instant may
    still pick the same one, and then the second ``RunWriter.create`` raises FileExistsError.
    """
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    directory = Path(directory)
    path = directory / f"{prefix}-{stamp}.h5"
    k = 2
    while path.exists() or _tmp_path(path).exists():
        path = directory / f"{prefix}-{stamp}-{k}.h5"
        k += 1
    return path


class RunWriter:
    """Appends to a run file by atomic whole-file commits (see the module docstring)."""

    def __init__(self, path, columns: dict[str, np.dtype], next_snapshot: int):
        self.path = Path(path)
        self._columns = columns  # name -> dtype, fixed by the first row ever written
        self._next_snapshot = next_snapshot
        self._rows: list[dict] = []
        self._snapshots: list[tuple[float, np.ndarray, np.ndarray, np.ndarray]] = []
        self._drop_after: float | None = None
        self._config: dict | None = None

    @classmethod
    def create(
        cls, path, config: dict, *, force: bool = False, extra_attrs: dict | None = None
    ) -> RunWriter:
        path = Path(path)
        if path.exists() and not force:
            raise FileExistsError(f"{path} exists; use --force to overwrite it")
        attrs = {"config": json.dumps(config, default=_json_default), **_provenance()}
        attrs.update(extra_attrs or {})
        tmp = _tmp_path(path)
        with h5py.File(tmp, "w", **_FILE_SPACE) as f:
            f.attrs.update(attrs)
            for name in ("timeseries", "snapshots", "checkpoint"):
                f.create_group(name, track_order=True)
        _publish(tmp, path)
        return cls(path, {}, 0)

    @classmethod
    def reopen(cls, path) -> RunWriter:
        path = Path(path)
        with h5py.File(path, "r") as f:
            columns = {name: ds.dtype for name, ds in f["timeseries"].items()}
            names = list(f["snapshots"])
        return cls(path, columns, max((int(n) for n in names), default=-1) + 1)

    def append_sample(self, row: dict[str, float | int]) -> None:
        if not self._columns:
            self._columns = {k: np.asarray(v).dtype for k, v in row.items()}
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

    def commit(self, checkpoint: dict | None = None) -> None:
        """Write the buffer (and replace the checkpoint, if one is given) atomically.

        With ``checkpoint=None`` the file's checkpoint is left as it was.
        """
        pending = (self._rows or self._snapshots or self._drop_after is not None
                   or self._config is not None)
        if checkpoint is None and not pending:
            return  # nothing would change: spare the copy
        if checkpoint is not None:
            _check_checkpoint(checkpoint)
        tmp = _tmp_path(self.path)
        next_snapshot = self._next_snapshot
        shutil.copyfile(self.path, tmp)
        try:
            with h5py.File(tmp, "r+") as f:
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
            _fsync_path(tmp)
            os.replace(tmp, self.path)
        except BaseException:
            # PATH is untouched and the buffer kept, so the commit can simply be retried.
            self._next_snapshot = next_snapshot
            tmp.unlink(missing_ok=True)
            raise
        self._rows.clear()
        self._snapshots.clear()
        self._drop_after = None
        self._config = None
        _fsync_path(self.path.parent, directory=True)  # after the clear: the data is in PATH now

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
        for name, dtype in self._columns.items():
            values = np.array([r[name] for r in self._rows], dtype=dtype)
            if name not in ts:
                ts.create_dataset(
                    name, shape=(0,), maxshape=(None,), chunks=(_CHUNK_ROWS,), dtype=dtype
                )
            ds = ts[name]
            n = ds.shape[0]
            ds.resize((n + values.size,))
            ds[n:] = values

    def _write_snapshots(self, snaps: h5py.Group) -> None:
        for t, pos, vel, ids in self._snapshots:
            g = snaps.create_group(f"{self._next_snapshot:06d}")
            g.attrs["t"] = t
            g["pos"], g["vel"], g["id"] = pos, vel, ids
            self._next_snapshot += 1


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
        elif isinstance(value, dict | list | tuple):
            # e.g. a numpy Generator's state, whose 128-bit integers fit no HDF5 type
            g.attrs[key] = json.dumps(value, default=_json_default)
            json_keys.append(key)
        else:
            g.attrs[key] = value
    if json_keys:
        g.attrs[_JSON_KEYS] = json_keys


def _read_checkpoint(g: h5py.Group) -> dict:
    json_keys = {_plain(k) for k in g.attrs.get(_JSON_KEYS, [])}
    out = {}
    for key, value in g.attrs.items():
        if key != _JSON_KEYS:
            out[key] = json.loads(value) if key in json_keys else _plain(value)
    out.update({key: ds[...] for key, ds in g.items()})
    return out


class Snapshot(NamedTuple):
    t: float
    pos: np.ndarray
    vel: np.ndarray
    id: np.ndarray


class Timeseries(Mapping):
    """Column name -> 1-D array, also by attribute (``series.vx_rms``); len() counts columns."""

    def __init__(self, columns: dict[str, np.ndarray]):
        self._columns = columns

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

    def __repr__(self) -> str:
        return f"Timeseries({self.n_rows} rows: {', '.join(self._columns)})"


class Run:
    """A run file, read-only and never held open.

    Attributes, timeseries, snapshot times and checkpoint are read at once; snapshot arrays are
    read on demand, each by opening and closing the file.
    """

    def __init__(self, path):
        self.path = Path(path)
        with h5py.File(self.path, "r") as f:
            attrs = {k: _plain(v) for k, v in f.attrs.items()}
            self.config: dict = json.loads(attrs.pop("config"))
            self.attrs: dict = attrs
            self.timeseries = Timeseries({k: ds[...] for k, ds in f["timeseries"].items()})
            snaps = f["snapshots"]
            self._snapshot_names = sorted(snaps)
            self.snapshot_times = np.array(
                [snaps[n].attrs["t"] for n in self._snapshot_names], dtype=np.float64
            )
            # Read with the timeseries, from the same version of the file, so the two agree.
            g = f.get("checkpoint")
            has_checkpoint = g is not None and (len(g) or len(g.attrs))
            self.checkpoint: dict | None = _read_checkpoint(g) if has_checkpoint else None

    def ring_config(self):
        """The run's configuration as a ``RingConfig`` (ConfigError if it is not one)."""
        from .config import ConfigError, RingConfig

        if not isinstance(self.config, dict):
            raise ConfigError(f"{self.path}'s config attribute is not an object.")
        return RingConfig.from_dict(self.config)

    def simulation(self, i: int = -1):
        """A new ``Simulation`` that starts from snapshot i (its particles, at its time), with
        the run's configuration; it writes a run file of its own when run. To continue this
        run bit for bit from its checkpoint, use ``Simulation.resume(path)`` instead."""
        from .simulation import Simulation

        snap = self.snapshot(i)
        sim = Simulation(self.ring_config(), pos=snap.pos, vel=snap.vel, t=snap.t)
        sim.state.ids = np.array(snap.id, dtype=np.int64)
        return sim

    @property
    def n_snapshots(self) -> int:
        return len(self._snapshot_names)

    def snapshot(self, i: int) -> Snapshot:
        name = self._snapshot_names[i]  # IndexError out of range; negative i counts from the end
        with h5py.File(self.path, "r") as f:
            g = f["snapshots"][name]
            return Snapshot(float(g.attrs["t"]), g["pos"][...], g["vel"][...], g["id"][...])

    def iter_snapshots(self) -> Iterator[Snapshot]:
        for i in range(self.n_snapshots):
            yield self.snapshot(i)

    def __repr__(self) -> str:
        return (
            f"Run({str(self.path)!r}, {self.timeseries.n_rows} samples, "
            f"{self.n_snapshots} snapshots)"
        )


def open_run(path) -> Run:
    return Run(path)
