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
PINNED = ("n", "lx", "ly", "epsilon", "rh_ratio", "seed", "gravity", "collisions",
          "integrator", "alpha", "dt_max", "dt_sei", "eta_coll", "collision_sweeps",
          "tree_theta", "gravity_precision", "slab_thickness", "max_filling", "v_init",
          "q_init_min", "orbits", "sample_every", "snapshot_every", "checkpoint_every")
REL_TOL = 1e-9
END_SLACK = 1e-9  # relative: the slack Simulation.run allows its own end
POLL_S = 0.5  # seconds between two looks at the futures for the progress display
READ_S = 5.0  # seconds between two reads of the running runs' checkpoints (how far they are)
KEY_PREFIX = "ringbox-run"  # task keys are KEY_PREFIX-<run name>-<random>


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
          progress: bool = True) -> dict[str, dict]:
    """Bring every task's run file to its end, in parallel; returns {name: task result}.

    Finished files are skipped without starting a cluster. Every file is checked against its
    config first (MismatchError). A task that fails leaves the others running; SweepError at
    the end names the failed ones.
    """
    tasks = list(tasks)
    todo = []
    results: dict[str, dict] = {}
    for task in tasks:
        s = status(task.path, RingConfig(**task.inputs))
        if s == "finished":
            results[task.name] = {"status": "finished", "wall_s": 0.0}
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

        failed = _wait(client, queue, submit, results, len(tasks) - len(todo), progress,
                       {t.name: t.path for t in todo})
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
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
          paths: dict | None = None) -> dict:
    """Submit the queued tasks, in order, as worker threads free up, and collect them as they
    finish, with a rich display of done / running / waiting runs on stderr; returns
    {name: error} of the failed ones."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

    failed: dict[str, str] = {}
    queue = list(queue)
    total = len(queue) + n_skipped
    bar = Progress(TextColumn("[bold]ringbox reproduce[/]"), BarColumn(), MofNCompleteColumn(),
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
