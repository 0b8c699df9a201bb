"""Many runs at once through dask.distributed: a LocalCluster on this machine by default, or an
existing cluster given by its scheduler's address.

Each run is one task, ``run_task(path, inputs)``: it creates the run file, or resumes it from
its checkpoint (``Simulation.resume(path).run(orbits=...)``), or does nothing when the file is
finished. So a sweep that was killed, or lost a worker, is completed by running it again (and
within a sweep, dask gives a lost worker's task to another worker, which resumes the file).

- A run file is *finished* when its checkpoint has reached the asked end (the timeseries'
  last sample may lie one sample interval before it); the checkpoint is committed with the
  final snapshot, so this is the one unambiguous mark. A file made with the same inputs to an
  earlier end is *partial*: resuming it to the asked end gives the asked run bit for bit.
- A file whose stored config differs from the asked one on the inputs (``PINNED``) is never
  mixed in: ``MismatchError`` before anything runs.
- Two processes never write one file: a task holds an exclusive ``fcntl`` lock on
  ``PATH.lock`` while it runs (released by the OS when the process dies, so a killed worker
  leaves no stale lock); a second task on a locked file fails at once with ``RunBusyError``.
  (The lock binds ringbox sweeps only: a file written by some other script is not protected.)
- Wall seconds spent on a run are recorded in ``PATH.wall``, one line 'FROM TO SECONDS' per
  call (the end it ran to, the seconds it took), for the cost figures of the reports.
- A finished run file may be a symbolic link to a file made elsewhere (reuse without a copy):
  it is only read. Paths are made absolute, never resolved, so the lock and ``.wall`` of an
  unfinished link lie beside the link, and the run file's atomic replacement on resume
  replaces the link by a file, leaving the original untouched.

Workers run one task at a time with one numba thread each (NUMBA_NUM_THREADS=1), so a machine
with c cores runs c runs at once: the runs are independent and single-thread numba is the
most efficient per core. Start a cluster by hand with::

    dask scheduler                                   # prints tcp://HOST:8786
    NUMBA_NUM_THREADS=1 dask worker tcp://HOST:8786 --nworkers 16 --nthreads 1

and on a batch system with dask-jobqueue (e.g. ``SLURMCluster(cores=16, processes=16,
job_script_prologue=["export NUMBA_NUM_THREADS=1"])``, ``cluster.scale(jobs=4)``, then pass
``cluster.scheduler_address``). Workers must import the same ringbox and see the run files'
directory (a shared file system).
"""

from __future__ import annotations

import contextlib
import math
import os
import time
import uuid
from collections.abc import Iterable
from dataclasses import dataclass, fields
from pathlib import Path

from ..core.config import ConfigError, RingConfig
from ..core.units import T_ORBIT

# The stored config must equal the asked one on these (floats to REL_TOL) to reuse a file.
# Every input that changes the trajectory is here: a user's grid may sweep any of them (the
# restitution law and the sizes included), and a file made with another value must not be
# taken for the asked run.
PINNED = ("n", "lx", "ly", "epsilon", "rh_ratio", "seed", "gravity", "collisions",
          "integrator", "alpha", "dt_max", "dt_sei", "eta_coll", "hermite_step", "eta_aarseth",
          "collision_sweeps",
          "collision_checks", "collision_backtrack", "tree_theta", "gravity_precision",
          "restitution", "restitution_vc", "restitution_exponent", "restitution_floor",
          "size_distribution",
          "size_ratio", "size_index", "slab_thickness", "max_filling", "v_init",
          "q_init_min", "orbits", "sample_every", "snapshot_every", "checkpoint_every")
REL_TOL = 1e-9
END_SLACK = 1e-9  # relative: the slack Simulation.run allows its own end
POLL_S = 0.5  # seconds between two looks at the futures for the progress display
READ_S = 5.0  # seconds between two reads of the running runs' checkpoints (how far they are)
KEY_PREFIX = "ringbox-run"  # task keys are KEY_PREFIX-<run name>-<random>
DEFAULT_LABEL = "ringbox sweep"  # the progress display's name of what runs, unless told


class MismatchError(ConfigError):
    """An existing run file was made with another configuration than the one asked for."""


class RunBusyError(RuntimeError):
    """Another process holds the run file's lock."""


class SweepError(RuntimeError):
    """Some runs failed; the others are done. Running the sweep again resumes the failed ones."""

    def __init__(self, failed: dict[str, str]):
        self.failed = failed
        lines = "; ".join(f"{name}: {why}" for name, why in failed.items())
        super().__init__(f"{len(failed)} run(s) failed ({lines}); run the same command again "
                         "to resume them from their checkpoints")


@dataclass(frozen=True)
class Task:
    name: str
    path: Path
    inputs: dict


def _target_end(config: dict) -> float:
    return float(config["orbits"]) * T_ORBIT


def mismatches(stored: dict, cfg: RingConfig) -> list[str]:
    """The PINNED keys on which a stored config differs from cfg, as 'key stored != asked'."""
    want = cfg.to_dict()
    defaults = {f.name: f.default for f in fields(RingConfig)}
    out = []
    for key in PINNED:
        # a key the file lacks was made before ringbox had it: the file used its default
        a, b = stored.get(key, defaults[key]), want[key]
        same = (isinstance(a, int | float) and not isinstance(a, bool) and isinstance(b, float)
                and math.isclose(a, b, rel_tol=REL_TOL)) or a == b
        if not same:
            out.append(f"{key} {a!r} != {b!r}")
    return out


def status(path: Path, cfg: RingConfig) -> str:
    """'missing', 'partial' (resumable: killed, or made with the same inputs to an earlier end,
    a prefix of the asked run) or 'finished'; MismatchError when the file holds another
    configuration (an end later than the asked one included)."""
    from ..core.runfile import open_run

    path = Path(path)
    if not path.exists():
        return "missing"
    try:
        run = open_run(path)
    except (OSError, KeyError, ValueError) as e:
        raise ConfigError(f"Cannot read the existing run file '{path}' ({e}); move it away "
                          "to run it afresh.") from None
    diff = mismatches(run.config, cfg)
    shorter = float(run.config.get("orbits", math.inf)) < cfg.orbits
    if shorter:  # resuming a shorter run to the asked end is the asked run (resume is exact)
        diff = [d for d in diff if not d.startswith("orbits ")]
    if diff:
        raise MismatchError(f"The existing run file '{path}' was made with another "
                            f"configuration ({', '.join(diff)}); move it away or choose "
                            "another --out.")
    if reached(run) >= cfg.orbits * T_ORBIT * (1 - END_SLACK):
        return "finished"
    return "partial"


def reached(run) -> float:
    """Time (1/Omega) up to which a run file holds the run: its checkpoint's."""
    ck = run.checkpoint
    return float(ck["t"]) if ck else 0.0


def wall_seconds(path: Path) -> float | None:
    """Wall seconds recorded beside a run file (``PATH.wall``): the sum over its lines (see
    ``wall_record``), None when there is no such file."""
    record = wall_record(path)
    return None if record is None else record[0]


def wall_record(path: Path) -> tuple[float, float | None] | None:
    """(seconds, orbits those seconds made) from ``PATH.wall``, None without the file. A line
    is 'FROM TO SECONDS' (a call of run_task that took the run from orbit FROM to TO), or, as
    older files have it, 'ORBITS SECONDS' or 'SECONDS'; the orbits are None when a line does
    not say where its call started. A call that was killed writes no line, so the seconds
    may cover only part of a run: the orbits say which part."""
    wall_file = Path(path).with_suffix(".wall")
    if not wall_file.exists():
        return None
    seconds, orbits = 0.0, 0.0
    try:
        for line in wall_file.read_text().splitlines():
            fields = [float(x) for x in line.split()]
            if not fields:
                continue
            seconds += fields[-1]
            if len(fields) == 3 and orbits is not None:
                orbits += fields[1] - fields[0]
            else:
                orbits = None
    except ValueError:
        return None
    return seconds, orbits


@contextlib.contextmanager
def _locked(path: Path):
    import fcntl

    with open(path.with_name(path.name + ".lock"), "w") as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise RunBusyError(f"'{path}' is being written by another process") from None
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def one_numba_thread() -> None:
    """Run numba kernels on one thread here, and keep the environment consistent with the
    thread pool. numba re-reads the environment at every compilation and refuses a
    NUMBA_NUM_THREADS that differs from the pool it launched; a dask worker whose numba was
    imported before the nanny set NUMBA_NUM_THREADS=1 (spawn re-imports the main script:
    validation/accuracy.py) launched a pool of os.cpu_count() threads, and then failed every
    task that had to compile a kernel (after any source change)."""
    import numba

    numba.set_num_threads(1)  # one run per core; NUMBA_NUM_THREADS=1 saves the pool's start
    os.environ["NUMBA_NUM_THREADS"] = str(numba.config.NUMBA_NUM_THREADS)


def run_task(path: str, inputs: dict) -> dict:
    """The task a worker runs: bring the run file at ``path`` to its end (create, resume, or
    nothing). Returns {status before, wall seconds of this call}."""
    from ..core.runfile import open_run
    from ..core.simulation import Simulation

    one_numba_thread()
    path = Path(path)
    cfg = RingConfig(**inputs)
    wall0 = time.perf_counter()
    with _locked(path):
        before = status(path, cfg)
        start = 0.0
        if before == "partial" and not open_run(path).checkpoint:
            before = "missing"  # killed before its first checkpoint: nothing to resume
        elif before == "partial":
            start = reached(open_run(path)) / T_ORBIT
        if before == "missing":
            Simulation(cfg).run(output=path, force=True)
        elif before == "partial":
            Simulation.resume(path).run(orbits=cfg.orbits)
        wall = time.perf_counter() - wall0
        if before != "finished":
            with open(path.with_suffix(".wall"), "a") as fh:
                fh.write(f"{start:g} {cfg.orbits:g} {wall:.1f}\n")
    return {"status": before, "wall_s": wall}


def _client(scheduler: str | None, n_workers: int | None):
    """A Client on the given scheduler, or on a new LocalCluster (and that cluster)."""
    from distributed import Client, LocalCluster

    if scheduler:
        try:
            return Client(scheduler, timeout="20s"), None
        except (OSError, TimeoutError) as e:
            raise ConfigError(f"Cannot reach the dask scheduler at {scheduler!r} ({e}).") from None
    n = n_workers or os.cpu_count() or 1
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                           dashboard_address=":0", env={"NUMBA_NUM_THREADS": "1"})
    return Client(cluster), cluster


def _cost_rank(task: Task) -> float:
    """The order tasks are handed to the workers: higher first."""
    cfg = RingConfig(**task.inputs)
    return float(cfg.n) ** 2 * cfg.orbits


def sweep(tasks: Iterable[Task], *, scheduler: str | None = None, n_workers: int | None = None,
          progress: bool | str = True) -> dict[str, dict]:
    """Bring every task's run file to its end, in parallel; returns {name: result}, each
    {"status": the file's status now ("finished"), "before": its status when the sweep
    began ("missing", "partial" or "finished": made, resumed or skipped), "wall_s": the
    seconds this sweep spent on it}.

    Finished files are skipped without starting a cluster. Every file is checked against its
    config first (MismatchError). A task that fails leaves the others running; SweepError at
    the end names the failed ones. ``progress``: False for no display, True for one named
    DEFAULT_LABEL, or the name to show (``ringbox reproduce table1``).
    """
    tasks = list(tasks)
    todo = []
    results: dict[str, dict] = {}
    for task in tasks:
        s = status(task.path, RingConfig(**task.inputs))
        if s == "finished":
            results[task.name] = {"status": "finished", "before": "finished", "wall_s": 0.0}
        else:
            todo.append(task)
    if not todo:
        return results
    client, cluster = _client(scheduler, n_workers)  # first: an unreachable one writes nothing
    try:
        for task in todo:
            task.path.parent.mkdir(parents=True, exist_ok=True)
        # the costliest first (N^2 x orbits, a proxy for either gravity solver), so that the
        # longest run does not start last and leave the other workers idle at the end. Tasks
        # are handed over one per free worker thread: submitted all at once, each with its own
        # key group, dask assigns them to workers' own queues at once, and a run queued behind
        # the longest one waits for it while another worker idles (seen: Table 3's N 10696).
        queue = sorted(todo, key=_cost_rank, reverse=True)

        def submit(t: Task):
            return client.submit(run_task, str(t.path.absolute()), t.inputs, pure=False,
                                 key=f"{KEY_PREFIX}-{t.name}-{uuid.uuid4().hex[:8]}")

        label = progress if isinstance(progress, str) else DEFAULT_LABEL
        failed = _wait(client, queue, submit, results, len(tasks) - len(todo), bool(progress),
                       {t.name: t.path for t in todo}, label=label)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    for task in todo:
        if task.name in results:
            # run_task says what it found; the caller asks what there is now
            found = results[task.name]
            results[task.name] = {"status": status(task.path, RingConfig(**task.inputs)),
                                  "before": found["status"], "wall_s": found["wall_s"]}
    if failed:
        raise SweepError(failed)
    return results


def _how_far(path: Path) -> str:
    from ..core.runfile import open_run

    try:
        run = open_run(path)
        return f" {reached(run) / T_ORBIT:.3g}/{float(run.config['orbits']):g}"
    except Exception:  # noqa: BLE001 - not written yet, or mid-replace: the display is a courtesy
        return ""


def _slots(client) -> int:
    """Worker threads of the cluster now (at least 1)."""
    try:
        return max(1, sum(client.nthreads().values()))
    except Exception:  # noqa: BLE001 - a scheduler that cannot say: one at a time
        return 1


def _wait(client, queue: list, submit, results: dict, n_skipped: int, progress: bool,
          paths: dict | None = None, *, label: str = DEFAULT_LABEL) -> dict:
    """Submit the queued tasks, in order, as worker threads free up, and collect them as they
    finish, with a rich display of done / running / waiting runs on stderr, headed ``label``;
    returns {name: error} of the failed ones."""
    from rich.console import Console
    from rich.markup import escape
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

    failed: dict[str, str] = {}
    queue = list(queue)
    total = len(queue) + n_skipped
    # the label is text, neither rich markup nor a format string (TextColumn formats it)
    heading = escape(label).replace("{", "{{").replace("}", "}}")
    bar = Progress(TextColumn(f"[bold]{heading}[/]"), BarColumn(), MofNCompleteColumn(),
                   TextColumn("{task.fields[text]}"), console=Console(stderr=True),
                   disable=not progress)
    with bar:
        job = bar.add_task("runs", total=total, completed=n_skipped, text="")
        pending: dict = {}
        far: dict[str, str] = {}
        last_read = -math.inf
        while pending or queue:
            for fut in [f for f in pending if f.done()]:
                name = pending.pop(fut)
                try:
                    results[name] = fut.result()
                except Exception as e:  # noqa: BLE001 - reported per run; the others go on
                    failed[name] = f"{type(e).__name__}: {e}"
            free = _slots(client) - len(pending) if queue else 0
            for _ in range(min(free, len(queue))):
                task = queue.pop(0)
                pending[submit(task)] = task.name
            try:
                busy = {key for keys in client.processing().values() for key in keys}
            except Exception:  # noqa: BLE001 - the display is a courtesy
                busy = set()
            running = sorted(name for f, name in pending.items() if f.key in busy)
            if progress and paths and time.monotonic() - last_read > READ_S:
                far = {name: _how_far(paths[name]) for name in running}  # orbits done/asked
                last_read = time.monotonic()
            shown = ", ".join(name + far.get(name, "") for name in running)
            done = total - len(pending) - len(queue)
            text = (f"{done - len(failed)} done ({n_skipped} already finished), "
                    f"{len(running)} running{': ' + shown if running else ''}, "
                    f"{len(pending) + len(queue) - len(running)} waiting"
                    + (f", {len(failed)} failed" if failed else ""))
            bar.update(job, completed=done, text=text)
            if pending:
                time.sleep(POLL_S)
    return failed


# --- a user's grid of runs (ringbox sweep) ---------------------------------------------------

GRID_TABLE = "grid"  # GRID.toml's table of lists, whose Cartesian product are the runs
RUNS_TABLE = "runs"  # and its optional array of tables, one run each, beside or instead
PHYSICAL_TABLE = "physical"  # a base ring given in SI (core/physical.py), as in ringbox run
DEFAULT_SWEEP_ROOT = Path("runs") / "sweeps"  # ringbox sweep's DIR: DEFAULT_SWEEP_ROOT/<stem>
SUMMARY_CACHE = "summaries.json"  # DIR's summaries, reused while a run file is unchanged
# characters kept in a run's file name; any other in a text value becomes '-'
_NAME_CHARS = frozenset("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789.+-")


def _config_keys() -> list[str]:
    return [f.name for f in fields(RingConfig) if f.init]


@dataclass(frozen=True)
class GridRun:
    """One run of a grid: ``name`` (its file is DIR/<name>.h5), ``values`` (each swept
    parameter's value: as given, or the run's resolved one where its [[runs]] entry leaves the
    parameter out), ``inputs`` (RingConfig's keyword arguments) and the resolved ``config``."""

    name: str
    values: dict
    inputs: dict
    config: RingConfig


@dataclass(frozen=True)
class Grid:
    """A user's sweep: the swept parameters (``params``, in the order given) and the runs.

    Made from a mapping (``Grid.from_mapping``) or a TOML file (``Grid.from_toml``) of
    RingConfig keys, the base of every run (a ``[physical]`` table included), plus

    * ``[grid]``: a table of non-empty lists; every combination of one value from each list is
      a run (the Cartesian product, the first key varying slowest);
    * ``[[runs]]``: tables of RingConfig keys, one run each, over the base (their keys are swept
      parameters too).

    Every run is checked by resolving its RingConfig, so a bad value stops the whole sweep with
    one ConfigError before anything runs.
    """

    params: tuple[str, ...]
    runs: tuple[GridRun, ...]

    @classmethod
    def from_toml(cls, path) -> Grid:
        """The grid of the TOML file at ``path`` (ConfigError for anything wrong with it)."""
        from ..core.config import parse_toml, read_config_text

        where = f"The grid file '{os.fspath(path)}'"
        return cls.from_mapping(parse_toml(read_config_text(path), where), where)

    @classmethod
    def from_mapping(cls, d, where: str = "The grid") -> Grid:
        """The grid of ``d`` (a GRID.toml as a dict); ``where`` names it in error messages."""
        import itertools
        from collections.abc import Mapping

        from ..core.config import expand_physical

        if not isinstance(d, Mapping):
            raise ConfigError(f"{where} must be a table of keys, got {type(d).__name__}.")
        keys = _config_keys()
        valid = [*keys, PHYSICAL_TABLE, GRID_TABLE, RUNS_TABLE]
        unknown = [k for k in d if k not in valid]
        if unknown:
            raise ConfigError(f"Unknown key{'s' * (len(unknown) > 1)} "
                              f"{', '.join(repr(k) for k in unknown)} in {_lower(where)}; valid "
                              f"keys are RingConfig's ({', '.join(keys)}), [{PHYSICAL_TABLE}], "
                              f"[{GRID_TABLE}] and [[{RUNS_TABLE}]].")
        base = {k: v for k, v in d.items() if k not in (GRID_TABLE, RUNS_TABLE)}
        grid = d.get(GRID_TABLE, {})
        runs = d.get(RUNS_TABLE, [])
        if not isinstance(grid, Mapping):
            raise ConfigError(f"{where}'s '{GRID_TABLE}' must be a table of lists "
                              "([grid] with lines such as tau = [0.4, 0.8]).")
        if not isinstance(runs, list) or not all(isinstance(r, Mapping) for r in runs):
            raise ConfigError(f"{where}'s '{RUNS_TABLE}' must be an array of tables "
                              f"([[{RUNS_TABLE}]] entries of RingConfig keys).")
        for key, values in grid.items():
            if key not in keys:
                raise ConfigError(f"The [{GRID_TABLE}] key {key!r} of {_lower(where)} is not a "
                                  f"RingConfig key; valid keys are {', '.join(keys)}.")
            if not isinstance(values, list):
                raise ConfigError(f"[{GRID_TABLE}] {key} must be a list of values, as in "
                                  f"{key} = [{_text(values)}], got {_shown(values)}.")
            if not values:
                raise ConfigError(f"[{GRID_TABLE}] {key} is an empty list; give it at least "
                                  "one value, or leave the key out.")
            if key in base:
                raise ConfigError(f"{key} is given both as a base value and in [{GRID_TABLE}] "
                                  f"of {_lower(where)}; keep one.")
        for k, run in enumerate(runs, 1):
            bad = [key for key in run if key not in keys]
            if bad:
                raise ConfigError(f"[[{RUNS_TABLE}]] entry {k} of {_lower(where)} has "
                                  f"{', '.join(repr(b) for b in bad)}, not RingConfig "
                                  f"key{'s' * (len(bad) > 1)}; valid keys are "
                                  f"{', '.join(keys)}.")
        points = [dict(zip(grid, combo, strict=True))
                  for combo in itertools.product(*grid.values())] if grid else []
        points += [dict(r) for r in runs]
        if not points:
            raise ConfigError(f"{where} has no runs: give a [{GRID_TABLE}] table of lists "
                              f"(tau = [0.4, 0.8]) or [[{RUNS_TABLE}]] entries.")
        params = tuple(dict.fromkeys([*grid, *(k for r in runs for k in r)]))
        out, seen = [], {}
        for point in points:
            for key, value in point.items():
                if isinstance(value, dict | list):
                    raise ConfigError(f"{key} = {_shown(value)} in {_lower(where)}: a swept "
                                      "value must be a number, a string or a boolean.")
            try:
                inputs = expand_physical({**base, **point})
                cfg = RingConfig(**inputs)
            except ConfigError as e:
                raise ConfigError(f"The run {_run_name(point)} of {_lower(where)}: {e}") from None
            # a parameter a [[runs]] entry leaves out: the base's value, else the resolved one
            values = {p: point[p] if p in point else inputs[p] if inputs.get(p) is not None
                      else getattr(cfg, p) for p in params}
            name = _run_name(values)
            if name in seen:
                raise ConfigError(f"{where} names the run {name} twice ({_shown(seen[name])} "
                                  f"and {_shown(point)}); each run must differ in a swept "
                                  "value.")
            seen[name] = point
            out.append(GridRun(name, values, inputs, cfg))
        return cls(params, tuple(out))

    def tasks(self, out) -> list[Task]:
        """The sweep's tasks: each run in ``out``/<name>.h5."""
        return [Task(r.name, Path(out) / f"{r.name}.h5", r.inputs) for r in self.runs]


def _lower(where: str) -> str:
    return where[:1].lower() + where[1:]


def _shown(value) -> str:
    from ..core.config import shown

    return shown(value)


def _text(value) -> str:
    """A swept value as it goes into a file name: TOML's spelling of booleans, the shortest
    round-trip repr of a float (0.3, 1e-05), text with anything but letters, digits and
    '.+-' as '-'."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return "".join(c if c in _NAME_CHARS else "-" for c in str(value))


def _run_name(values: dict) -> str:
    """'tau0.4_epsilon0.5': each swept parameter and its value, in the grid's order."""
    return "_".join(f"{k}{_text(v)}" for k, v in values.items()) or "base"


def read_grid(grid) -> Grid:
    """``grid`` as a Grid: a Grid, a mapping (a GRID.toml as a dict) or the path of a TOML
    file."""
    if isinstance(grid, Grid):
        return grid
    if isinstance(grid, str | os.PathLike):
        return Grid.from_toml(grid)
    return Grid.from_mapping(grid)


def summary_column(grid: Grid, key: str) -> str:
    """The table's column of summary quantity ``key``: the key itself, or ``<key>_summary``
    when the grid sweeps a parameter of that name (its column holds the asked value; the
    summary's, what the run has: tau when n was derived from it)."""
    return f"{key}_summary" if key in grid.params else key


def table_columns(grid: Grid) -> list[str]:
    """The summary table's columns: run, status, the swept parameters, then every quantity of
    ``ringbox analyze`` (paper.summary.QUANTITIES, ``summary_column``) and its notes."""
    from ..paper.summary import KEYS

    return ["run", "status", *grid.params, *(summary_column(grid, k) for k in KEYS), "notes"]


def summary_table(grid, out, *, t_min_orbits: float | None = None,
                  progress=None) -> list[dict]:
    """One row per run of ``grid`` (a Grid, mapping or TOML path) in ``out``: its name, its
    status (``status``), its swept values and, for a finished run, the quantities of
    ``ringbox analyze`` (paper.summary.summarize, the averages from ``t_min_orbits``, default
    the relaxation time), in ``table_columns``' order; the quantities of an unfinished run are
    None. Summaries are kept in out/summaries.json and reused while a run file is unchanged.
    ``progress(done, total)`` is called as the runs are analysed."""
    import json

    from ..paper.summary import KEYS, summarize

    grid = read_grid(grid)
    out = Path(out)
    cache_path = out / SUMMARY_CACHE
    try:
        cache = json.loads(cache_path.read_text())
        cache = cache if isinstance(cache, dict) else {}
    except (OSError, ValueError):
        cache = {}
    rows, changed = [], False
    for k, (run, task) in enumerate(zip(grid.runs, grid.tasks(out), strict=True)):
        state = status(task.path, run.config)
        row = {"run": run.name, "status": state, **run.values}
        summary = {}
        if state == "finished":
            st = task.path.stat()
            stamp = [st.st_size, st.st_mtime_ns, t_min_orbits]
            entry = cache.get(run.name)
            if isinstance(entry, dict) and entry.get("stamp") == stamp:
                summary = entry.get("summary") or {}
            else:
                summary = summarize(task.path, t_min_orbits)
                cache[run.name] = {"stamp": stamp, "summary": summary}
                changed = True
        for key in KEYS:
            row[summary_column(grid, key)] = summary.get(key)
        notes = summary.get("notes") or {}
        row["notes"] = "; ".join(f"{key}: {why}" for key, why in notes.items()) or None
        rows.append(row)
        if progress is not None:
            progress(k + 1, len(grid.runs))
    if changed:
        with contextlib.suppress(OSError):  # a cache: the table is right without it
            cache_path.write_text(json.dumps(cache, indent=1, allow_nan=False) + "\n")
    return rows


def write_csv(rows: list[dict], path, columns: list[str]) -> Path:
    """The summary table as CSV at ``path``: a header of ``columns``, one line per row (None
    as an empty field); returns the path."""
    import csv

    path = Path(path)
    with open(path, "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(columns)
        for row in rows:
            writer.writerow(["" if row.get(c) is None else row.get(c) for c in columns])
    return path


def sweep_grid(grid, out, *, scheduler: str | None = None, n_workers: int | None = None,
               progress: bool | str = True, csv=None, t_min_orbits: float | None = None,
               summary_progress=None) -> list[dict]:
    """Run every run of ``grid`` (a Grid, a mapping or the path of a GRID.toml) in its own
    file ``out``/<name>.h5 through ``sweep`` (resumable: finished files are skipped, partial
    ones resumed), then write the summary table to ``csv`` (default ``out``/summary.csv) and
    return its rows (``summary_table``). When runs fail the table of the others is written
    first, then SweepError is raised."""
    grid = read_grid(grid)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    csv_path = out / "summary.csv" if csv is None else Path(csv)
    failure = None
    try:
        sweep(grid.tasks(out), scheduler=scheduler, n_workers=n_workers, progress=progress)
    except SweepError as e:
        failure = e
    rows = summary_table(grid, out, t_min_orbits=t_min_orbits, progress=summary_progress)
    write_csv(rows, csv_path, table_columns(grid))
    if failure is not None:
        raise failure
    return rows
