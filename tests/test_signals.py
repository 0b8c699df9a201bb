"""SIGINT, SIGTERM and SIGHUP during a run: a stop between two steps, a checkpoint there, one line.

In the library (a signal raised inside a step, in this process): the run raises a
KeyboardInterrupt (``RunInterrupted``) after committing a checkpoint of the step it stopped at,
which is no cadence time, and that checkpoint resumes bit for bit, for every integrator and
solver of the golden test. A second signal during that commit waits for it; the handlers are the
run's only while it runs, in the main thread, and SIG_IGN is respected.

On the command line (fault injection): SIGINT and SIGTERM at random moments of a ``ringbox run``
whose wall time is mostly kernels, each followed by the checks "the committed file is whole" and
"resume gives the run that never stopped, bit for bit", and "exit 130 / 143, one line on
stderr" (besides what the progress bar leaves). ``RINGBOX_HEAVY_TESTS=1`` adds a 12-signal
version (not in CI).
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import threading

import numpy as np
import pytest
from test_golden import METHODS
from test_resume import (
    _assert_same_checkpoint,
    _assert_same_run,
    _assert_whole,
    _env,
    _reference_run,
    _resume_to_the_end,
    _ringbox_cmd,
    _start,
    _version,
    _watch,
)

from ringbox import RingConfig, Simulation, open_run

TWO_PI = 2.0 * math.pi

# --- 1. in the library: a signal inside a step ----------------------------------------------

SMALL = dict(n=200, lx=30.0, ly=30.0, rh_ratio=0.82, epsilon=0.5, seed=3,
             sample_every=0.016, snapshot_every=0.04, checkpoint_every=0.05, orbits=0.1)
CADENCES = ("sample_every", "snapshot_every", "checkpoint_every")
STOP_STEP = 41  # the signal arrives during this step (1-based), whose end is no cadence time


# the golden test's combinations: every solver each integrator accepts, collisions on and off
CASES = [(*m, c) for m in METHODS for c in (True, False)]
CASE_IDS = [f"{i}-{g}{'32' if p == 'float32' else ''}-{'coll' if c else 'nocoll'}"
            for i, g, p, c in CASES]


def _config(case) -> RingConfig:
    integrator, gravity, precision, collisions = case
    return RingConfig(**dict(SMALL, collisions=collisions), integrator=integrator,
                      gravity=gravity, gravity_precision=precision)


def _on_cadence(cfg: RingConfig, t: float) -> bool:
    return any(abs(t - round(t / (getattr(cfg, c) * TWO_PI)) * getattr(cfg, c) * TWO_PI)
               < 1e-9 * max(1.0, t) for c in CADENCES)


def _signal_in_step(sim, k, signum=signal.SIGINT, also=()):
    """Make the k-th step of sim's integrator raise signum (then the signals in ``also``) in
    this process, in the middle of the step."""
    advance = sim.integrator.advance
    calls = [0]

    def advance_and_signal(state, h, prep, collide=None):
        out = advance(state, h, prep, collide)
        calls[0] += 1
        if calls[0] == k:
            for s in (signum, *also):
                signal.raise_signal(s)
        return out

    sim.integrator.advance = advance_and_signal


@pytest.fixture(scope="module")
def references(tmp_path_factory):
    d = tmp_path_factory.mktemp("signal-references")
    out = {}
    for case, name in zip(CASES, CASE_IDS, strict=True):
        path = d / f"{name}.h5"
        Simulation(_config(case)).run(output=path)
        out[case] = open_run(path)
    return out


@pytest.mark.parametrize("method", CASES, ids=CASE_IDS)
def test_a_signal_inside_a_step_commits_there_and_resumes_bit_for_bit(tmp_path, references,
                                                                      method):
    cfg = _config(method)
    path = tmp_path / "stopped.h5"
    sim = Simulation(cfg)
    _signal_in_step(sim, STOP_STEP)
    with pytest.raises(KeyboardInterrupt) as info:  # what a notebook has always caught
        sim.run(output=path)
    # the checkpoint is the state the step ended at, though that is no cadence time
    run = _assert_whole(path)
    ck = run.checkpoint
    assert ck["n_steps"] == STOP_STEP and ck["t"] == sim.t
    assert np.array_equal(ck["pos"], sim.pos) and np.array_equal(ck["vel"], sim.vel)
    assert not _on_cadence(cfg, ck["t"]), "the case is a stop off the cadences"
    e = info.value
    assert (e.signum, e.t, e.path, e.finished) == (signal.SIGINT, sim.t, path, False)
    assert e.exit_status == 130 and "SIGINT" in str(e)
    # and resuming from it is the run that never stopped
    resumed = Simulation.resume(path).run()
    ref = references[method]
    _assert_same_run(resumed, ref)
    _assert_same_checkpoint(resumed, ref)
    assert np.array_equal(resumed.snapshot_times, ref.snapshot_times)
    assert resumed.config == ref.config


def test_more_signals_during_the_final_commit_wait_for_it(tmp_path, references, monkeypatch):
    """The second and third signal land inside the commit of the stop's checkpoint (its copy
    written, before it replaces the file): the commit finishes, the run stops on the first."""
    from ringbox.core import runfile

    method = ("sei", "direct", "float64", True)
    path = tmp_path / "stopped.h5"
    sim = Simulation(_config(method))
    _signal_in_step(sim, STOP_STEP)
    replace = runfile.os.replace
    seen = []

    def replace_with_signals(src, dst):
        if sim.n_steps == STOP_STEP and not seen:  # the stop's commit, not a cadence one
            seen.append(sim.t)
            signal.raise_signal(signal.SIGINT)
            signal.raise_signal(signal.SIGINT)
        return replace(src, dst)

    monkeypatch.setattr(runfile.os, "replace", replace_with_signals)
    with pytest.raises(KeyboardInterrupt) as info:
        sim.run(output=path)
    monkeypatch.undo()
    assert seen == [sim.t], "the signals were not sent inside the stop's commit"
    run = _assert_whole(path)
    assert run.checkpoint["t"] == sim.t == info.value.t
    assert run.checkpoint["n_steps"] == STOP_STEP
    resumed = Simulation.resume(path).run()
    _assert_same_run(resumed, references[method])
    _assert_same_checkpoint(resumed, references[method])


def test_a_signal_as_the_run_ends_leaves_the_whole_run(tmp_path, references):
    method = ("hermite", "direct", "float64", True)
    path = tmp_path / "ended.h5"
    sim = Simulation(_config(method))
    record = sim._record_events

    def record_and_signal(force_snapshot=False, final=False):
        if final:
            signal.raise_signal(signal.SIGINT)
        record(force_snapshot=force_snapshot, final=final)

    sim._record_events = record_and_signal
    with pytest.raises(KeyboardInterrupt) as info:
        sim.run(output=path)
    e = info.value
    assert e.finished and e.signum == signal.SIGINT and e.exit_status == 130
    run = _assert_whole(path)
    _assert_same_run(run, references[method])
    _assert_same_checkpoint(run, references[method])


STOP_SIGNALS = [s for s in (signal.SIGINT, signal.SIGTERM, getattr(signal, "SIGHUP", None))
                if s is not None]


def test_a_signal_during_the_set_up_waits_for_its_kernels(monkeypatch):
    """Simulation(cfg) runs kernels (initial conditions, the first gravity): Ctrl-C there is a
    KeyboardInterrupt once they are done; a second Ctrl-C is one at once."""
    from ringbox.core import simulation

    initial_conditions = simulation.initial_conditions
    reached = []

    def initial_conditions_and_signal(config, times=1):
        out = initial_conditions(config)
        for i in range(times):
            signal.raise_signal(signal.SIGINT)
            reached.append(i)  # not reached if the KeyboardInterrupt comes here
        return out

    before = signal.getsignal(signal.SIGINT)
    monkeypatch.setattr(simulation, "initial_conditions", initial_conditions_and_signal)
    with pytest.raises(KeyboardInterrupt):
        Simulation(RingConfig(**SMALL))
    assert reached == [0]  # the set-up went on to its end
    reached.clear()
    monkeypatch.setattr(simulation, "initial_conditions",
                        lambda config: initial_conditions_and_signal(config, times=2))
    with pytest.raises(KeyboardInterrupt):
        Simulation(RingConfig(**SMALL))
    assert reached == [0]  # the second one stopped it where it was
    assert signal.getsignal(signal.SIGINT) is before


def test_the_handlers_are_the_runs_only_while_it_runs(tmp_path):
    cfg = RingConfig(**dict(SMALL, orbits=0.02), integrator="sei", collisions=True)
    ignored = STOP_SIGNALS[-1]  # SIGHUP where there is one: as under nohup
    saved = signal.signal(ignored, signal.SIG_IGN)
    try:
        before = {s: signal.getsignal(s) for s in STOP_SIGNALS}
        sim = Simulation(cfg)
        during = []
        advance = sim.integrator.advance

        def advance_and_look(state, h, prep, collide=None):
            during.append({s: signal.getsignal(s) for s in STOP_SIGNALS})
            return advance(state, h, prep, collide)

        sim.integrator.advance = advance_and_look
        sim.run(output=tmp_path / "main.h5")
        assert during and all(d[ignored] is signal.SIG_IGN for d in during)  # left ignored
        replaced = [s for s in STOP_SIGNALS if s != ignored]
        assert all(d[s] is not before[s] for d in during for s in replaced)
        assert {s: signal.getsignal(s) for s in STOP_SIGNALS} == before  # restored

        # a run in another thread (a dask worker's) cannot and does not touch them
        errors = []

        def in_thread():
            try:
                Simulation(cfg).run(output=tmp_path / "thread.h5")
            except BaseException as e:  # noqa: BLE001 - reported below
                errors.append(e)

        worker = threading.Thread(target=in_thread)
        worker.start()
        worker.join()
        assert not errors, errors
        assert open_run(tmp_path / "thread.h5").checkpoint["t"] == cfg.orbits * TWO_PI
        assert {s: signal.getsignal(s) for s in STOP_SIGNALS} == before
    finally:
        signal.signal(ignored, saved)


# --- 2. on the command line: signals at random moments -------------------------------------
#
# A run whose wall time is mostly kernels: SEI with direct gravity at N 2000, a few ms a step,
# about 80% of it in the gravity kernel and 8% in the collision one (sim.timers, 2 threads), so
# a random moment is mostly inside a kernel. Moments are anchored to the run's own commits, as
# in test_resume.py: a random fraction f of an interval between two commits after the k-th, k
# random; the interval is the run's own last one, so the moment stays inside the next interval
# however the load of the machine changes.

SIG_ORBITS = 0.1
SIG_ARGS = ["--n", "2000", "--lx", "50", "--ly", "50", "--rh-ratio", "0.82", "--epsilon", "0.5",
            "--integrator", "sei", "--gravity", "direct", "--sample-every", "0.01",
            "--checkpoint-every", "0.02"]


def _sig_run_cmd(path, *extra):
    return _ringbox_cmd("run", *SIG_ARGS, "--orbits", str(SIG_ORBITS), "--output", str(path),
                        *extra)


@pytest.fixture(scope="module")
def signal_reference(tmp_path_factory):
    """The uninterrupted run; and the median seconds between its commits."""
    return _reference_run(tmp_path_factory.mktemp("signal-cli"), SIG_ARGS, _sig_run_cmd,
                          2 + round(SIG_ORBITS / 0.02))


def _signal_after_commit(proc, path, k, f, signum):
    """Send signum f times the last interval between commits after the k-th (k >= 3)."""
    times, running = _watch(path, proc, k)
    assert running, "the run ended before the signal"
    with pytest.raises(subprocess.TimeoutExpired):  # else the run ended before the signal
        proc.wait(timeout=f * (times[-1] - times[-2]))
    proc.send_signal(signum)


def _stop_and_check(path, ref, signum, k, f):
    """Send signum at (k, f) (``_signal_after_commit``); check the exit, stderr, the file, then
    resume to the end and check it is the reference. Returns where it stopped."""
    proc = _start(_sig_run_cmd(path), stderr=subprocess.PIPE)
    _signal_after_commit(proc, path, k, f, signum)
    _, err = proc.communicate(timeout=300)
    status = 128 + signum  # 130 SIGINT, 143 SIGTERM, 129 SIGHUP
    assert proc.returncode == status, (proc.returncode, err)
    lines = err.strip("\n").splitlines()
    # one line, after at most the progress bar's remains (rich's last frame, one line)
    assert "Traceback" not in err and len(lines) <= 2, err
    name = signal.Signals(signum).name
    assert lines[-1].startswith(f"ringbox: stopped by {name} at t = "), err
    assert lines[-1].endswith(f"continue with 'ringbox resume {path}'."), err
    assert all(line.startswith("ringbox ") for line in lines[:-1]), err
    t_stop = _assert_whole(path).checkpoint["t"]
    assert f"t = {t_stop / TWO_PI:.6g} orbits" in lines[-1]
    assert _resume_to_the_end(path, _sig_run_cmd) == "resumed"
    run = _assert_whole(path)
    _assert_same_run(run, ref)
    _assert_same_checkpoint(run, ref)
    assert run.config == ref.config
    assert np.array_equal(run.snapshot_times, ref.snapshot_times)
    return t_stop


def _moments(n, seed, signals=(signal.SIGINT, signal.SIGTERM)):
    """n (signal, k, f): the signals in turn, after the 3rd to 5th commit (t = 0.02 to 0.06
    orbits: 1 is the file's creation, 2 the commit at t = 0), f uniform in [0, 1)."""
    rng = np.random.default_rng(seed)
    return [(signals[i % len(signals)], int(rng.integers(3, 6)), float(rng.uniform(0, 1)))
            for i in range(n)]


def _check_moments(tmp_path, signal_reference, moments):
    ref, interval = signal_reference
    stops = []
    for i, (signum, k, f) in enumerate(moments):
        stops.append(_stop_and_check(tmp_path / f"stopped-{i}.h5", ref, signum, k, f))
    print(f"{interval * 1e3:.0f} ms between commits; stopped at "
          f"{[round(t / TWO_PI, 6) for t in stops]} orbits")
    # most stops are off the cadences: the checkpoints they commit are of arbitrary steps
    assert sum(not _on_cadence(ref.ring_config(), t) for t in stops) >= len(stops) // 2


def test_sigint_and_sigterm_at_random_moments_then_resume_is_bit_for_bit(tmp_path,
                                                                         signal_reference):
    _check_moments(tmp_path, signal_reference, _moments(4, 20240918))


@pytest.mark.skipif(not hasattr(signal, "SIGHUP"), reason="no terminals to hang up here")
def test_a_terminal_that_hangs_up_stops_the_run_with_a_checkpoint(tmp_path, signal_reference):
    """The run in a terminal (a pty) that goes away mid-run: SIGHUP, exit 129, the committed
    file whole, and resume the run that never stopped."""
    import pty
    import select
    import sys
    import time

    ref, _ = signal_reference
    path = tmp_path / "hung-up.h5"
    pid, fd = pty.fork()
    if pid == 0:  # the child: the run, its terminal the pty
        try:
            os.execve(sys.executable, _sig_run_cmd(path), _env())
        finally:
            os._exit(127)
    commits, last, deadline = 0, None, time.monotonic() + 300
    try:
        while commits < 4 and time.monotonic() < deadline:  # t = 0.02 orbits committed
            if select.select([fd], [], [], 0.001)[0]:
                os.read(fd, 65536)  # what it writes to its terminal
            version = _version(path)
            if version != last:
                commits, last = commits + 1, version
    finally:
        os.close(fd)  # the terminal hangs up
    _, status = os.waitpid(pid, 0)
    assert commits == 4 and os.waitstatus_to_exitcode(status) == 129
    assert _assert_whole(path).checkpoint["t"] >= 0.02 * TWO_PI
    assert _resume_to_the_end(path, _sig_run_cmd) == "resumed"
    run = _assert_whole(path)
    _assert_same_run(run, ref)
    _assert_same_checkpoint(run, ref)


@pytest.mark.skipif(not os.environ.get("RINGBOX_HEAVY_TESTS"),
                    reason="12 signals, a few minutes: set RINGBOX_HEAVY_TESTS=1")
def test_twelve_signals_at_random_moments_then_resume_is_bit_for_bit(tmp_path,
                                                                     signal_reference):
    _check_moments(tmp_path, signal_reference, _moments(12, 11, tuple(STOP_SIGNALS)))
