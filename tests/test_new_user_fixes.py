"""What a new user found (issue 16, item 6): each case as it was met, and its fix.

1. ``analyze`` on a 3-orbit run called the long-period end of the searched band a regular
   oscillation (significance 21, 87% of the variance at exactly T / 4): a maximum at the edge of
   the band is no peak (``analysis.spectrum.EDGE_DROP``), and the note says so.
2. A run shorter than its relaxation was averaged from t = 0 without a word: ``summarize`` notes
   it under ``notes["t_min"]`` and warns (``summary.short_relaxation``).
3. Ctrl-C at 0.40 orbit of a run with the default checkpoint cadence (0.5 orbit): the stop
   commits the state reached, and resume goes on from there, bit for bit, for SIGINT, SIGTERM
   and SIGHUP alike; on the command line through a real terminal's Ctrl-C.
4. The progress bar lost its ETA in an 80-column terminal: it is always whole.
"""

from __future__ import annotations

import io
import math
import os
import re
import signal
import subprocess
import sys
import time
import warnings
from types import SimpleNamespace

import numpy as np
import pytest
from click.testing import CliRunner
from test_resume import _assert_same_checkpoint, _assert_same_run, _assert_whole, _env

from ringbox import RingConfig, Simulation, open_run
from ringbox.analysis.spectrum import SIGNIFICANCE_THRESHOLD, peak_period
from ringbox.cli import cli
from ringbox.core.runfile import RunWriter
from ringbox.paper.summary import AnalysisWarning, summarize

TWO_PI = 2.0 * math.pi
DT = 0.016 * TWO_PI  # the default sampling interval


# --- 1. a maximum at the edge of the searched band is no peak --------------------------------


def _ar1(n, r, rng):
    e = rng.normal(size=n + 2000)
    x = np.empty_like(e)
    x[0] = e[0]
    for k in range(1, len(e)):
        x[k] = r * x[k - 1] + e[k]
    return x[2000:]


def _red_short_series(seed):
    """140 samples (2.2 orbits) of integrated AR(1) noise: its power rises past the AR(1) fit
    toward long periods, out of the band [4 dt, T / 4]."""
    return np.arange(140) * DT, np.cumsum(_ar1(140, 0.9, np.random.default_rng(seed)))


# seeds whose series the old rule called a regular oscillation: maximum at the band's end
# (0, 1) and a few padded bins inside it, still on the rise (12, 38)
RED_SEEDS = [0, 1, 12, 38]


@pytest.mark.parametrize("seed", RED_SEEDS)
def test_red_noise_rising_to_the_long_period_edge_is_no_regular_oscillation(seed):
    t, x = _red_short_series(seed)
    res = peak_period(t, x)
    # what used to pass both tests, and would have been reported as a period
    assert res.significance > SIGNIFICANCE_THRESHOLD and res.power_fraction >= 0.5
    assert res.period is None and res.uncertainty is None
    assert res.edge == "long"
    lo, hi = res.band
    assert lo == pytest.approx(4 * DT) and hi == pytest.approx(len(t) * DT / 4)
    # the candidate is within a natural bin (1 / T) of the band's end (at 4 / T), unrefined:
    # not extrapolated out of the band
    assert hi * 4 / 5 <= res.candidate <= hi * (1 + 1e-12)


def test_red_noise_short_series_are_no_longer_called_regular():
    hits = []
    for seed in range(60):
        t, x = _red_short_series(seed)
        hits.append(peak_period(t, x).period is not None)
    assert sum(hits) == 0  # 18 of these 60 were "regular oscillations" before


@pytest.mark.parametrize("cycles, seed", [(6.0, 0), (9.5, 1), (20.0, 2), (35.0, 3)])
def test_an_interior_peak_is_still_found_with_its_period(cycles, seed):
    """A sine well inside the band, in noise, in the same short series (190 samples, 3 orbits):
    found, with its period within the quoted uncertainty, and no edge."""
    rng = np.random.default_rng(seed)
    n = 190
    t = np.arange(n) * DT
    period = n * DT / cycles
    x = 3.0 + np.sin(TWO_PI * t / period + seed) + 0.5 * rng.normal(size=n)
    res = peak_period(t, x)
    assert res.edge is None
    assert res.period is not None and abs(res.period - period) < res.uncertainty
    assert res.candidate == res.period


def _write_series(path, t, vx):
    """A run file holding only a timeseries (vx_rms as given), no snapshots: summarize stops
    after the spectrum."""
    cfg = RingConfig(n=200, lx=30.0, ly=30.0, orbits=float(t[-1] / TWO_PI)).to_dict()
    w = RunWriter.create(path, cfg)
    for k in range(len(t)):
        w.append_sample({"t": float(t[k]), "vx_rms": float(vx[k]), "vy_rms": 1.5,
                         "vz_rms": 1.0, "dt": 0.01, "n_collisions": 3, "max_overlap": 0.0,
                         "n_steps": k})
    w.commit()
    return path


def test_analyze_says_the_maximum_lies_at_the_edge_of_the_band(tmp_path):
    t, x = _red_short_series(RED_SEEDS[0])
    path = _write_series(tmp_path / "red.h5", 2.0 * TWO_PI + t, 3.0 + 0.05 * x)
    d = summarize(path, t_min_orbits=2.0)  # the whole series, as its MSER would not cut it
    assert d["spectrum_peak_period"] is None and d["spectrum_peak_err"] is None
    assert d["spectrum_significance"] > SIGNIFICANCE_THRESHOLD
    why = d["notes"]["spectrum_peak_period"]
    assert why.startswith("no regular oscillation")
    assert "long-period edge of the searched band" in why and "is no peak" in why
    hi = len(t) * DT / 4 / TWO_PI
    assert f"{hi:.3g} t_K" in why and d["spectrum_candidate_period"] <= hi * (1 + 1e-12)


# --- 2. a run shorter than its relaxation ------------------------------------------------


def _relaxing_series(orbits, t0=0.0, seed=0):
    """vx_rms of a fresh run: a transient from 6 down to 3 r_h Omega within about an orbit,
    then noise."""
    rng = np.random.default_rng(seed)
    t = t0 * TWO_PI + np.arange(int(round(orbits / 0.016)) + 1) * DT
    return t, 3.0 + 3.0 * np.exp(-(t - t[0]) / (0.3 * TWO_PI)) + 0.1 * rng.normal(size=len(t))


def test_a_run_shorter_than_its_relaxation_is_noted_and_warned(tmp_path):
    # 0.25 orbit: 17 samples, fewer than relaxation_time's 4 batches: t_min is the first sample
    path = _write_series(tmp_path / "short.h5", *_relaxing_series(0.25))
    with pytest.warns(AnalysisWarning) as caught:
        d = summarize(path)
    assert d["t_min"] == 0.0
    why = d["notes"]["t_min"]
    assert "shorter than the 8 batches of 1 orbit" in why
    assert "start at its first sample, t = 0 orbits, and include the initial transient" in why
    assert [str(w.message) for w in caught] == [why]
    # the transient is in the average: it is well above the 3.0 the series settles at
    assert d["vx_rms"] > 3.3


# vx_rms of the first 0.5 orbit of the N 21290, tau 1.2 run (runs/issue13/relax_n21290_tau1.2.h5)
RELAXING_HALF_ORBIT = [7.02, 6.61, 6.37, 6.26, 6.22, 6.22, 6.2, 6.2, 6.19, 6.18, 6.12, 6.06, 5.96,
                       5.85, 5.75, 5.6, 5.4, 5.22, 5.01, 4.8, 4.59, 4.39, 4.2, 4.0, 3.81, 3.65,
                       3.5, 3.37, 3.26, 3.17, 3.1, 3.03]


def test_a_real_half_orbit_whose_mser_keeps_the_start_is_noted(tmp_path):
    """MSER over 5-sample batches of a real run's first 0.5 orbit, still falling, keeps it
    all: t_min 0."""
    vx = np.array(RELAXING_HALF_ORBIT)
    path = _write_series(tmp_path / "half.h5", np.arange(len(vx)) * DT, vx)
    with pytest.warns(AnalysisWarning, match="include the initial transient"):
        d = summarize(path)
    assert d["t_min"] == 0.0 and "t_min" in d["notes"]


def test_the_cli_prints_the_warning_as_one_line(tmp_path):
    path = _write_series(tmp_path / "short.h5", *_relaxing_series(0.25))
    r = CliRunner().invoke(cli, ["analyze", str(path), "--json"], catch_exceptions=False)
    assert r.exit_code == 0
    lines = r.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("ringbox: warning: the run is 0.256 orbits")
    assert '"t_min": 0.0' in r.stdout


@pytest.mark.parametrize("t0", [0.0, 30.0], ids=["fresh", "continued"])
def test_a_long_relaxed_run_gets_no_warning(tmp_path, t0):
    """10 orbits: the fresh run's transient is cut (t_min > 0); the run continued from a relaxed
    state (no transient) keeps its first sample, judged on whole-orbit batches. Neither warns."""
    t, vx = _relaxing_series(10.0, t0=t0)
    if t0:
        vx = 3.0 + 0.1 * np.random.default_rng(1).normal(size=len(t))
    path = _write_series(tmp_path / "long.h5", t, vx)
    with warnings.catch_warnings():
        warnings.simplefilter("error", AnalysisWarning)
        d = summarize(path)
    assert "t_min" not in d["notes"]
    if t0:
        assert d["t_min"] == pytest.approx(t0)
    else:
        assert d["t_min"] > 0.5
    assert d["vx_rms"] == pytest.approx(3.0, abs=0.05)


def test_a_t_min_given_is_not_second_guessed(tmp_path):
    path = _write_series(tmp_path / "short.h5", *_relaxing_series(0.25))
    with warnings.catch_warnings():
        warnings.simplefilter("error", AnalysisWarning)
        d = summarize(path, t_min_orbits=0.0)
    assert d["t_min"] == 0.0 and "t_min" not in d["notes"]


# --- 3. a signal at 0.40 orbit with the default checkpoint cadence ----------------------------

SIG_CFG = dict(n=200, lx=30.0, ly=30.0, rh_ratio=0.82, epsilon=0.5, seed=3, integrator="sei",
               orbits=0.5)  # every cadence the default: checkpoints at 0 and 0.5 orbit only
STOP_SIGNALS = [s for s in (signal.SIGINT, signal.SIGTERM, getattr(signal, "SIGHUP", None))
                if s is not None]


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    path = tmp_path_factory.mktemp("default-cadence") / "reference.h5"
    cfg = RingConfig(**SIG_CFG)
    assert cfg.checkpoint_every == 0.5  # the case is the default cadence
    return Simulation(cfg).run(output=path)


def _signal_at_orbits(sim, orbits, signum):
    """Make the step of sim that ends past ``orbits`` raise signum in this process."""
    advance = sim.integrator.advance
    sent = []

    def advance_and_signal(state, h, prep, collide=None):
        out = advance(state, h, prep, collide)
        if not sent and state.t + h >= orbits * TWO_PI:
            sent.append(state.t + h)
            signal.raise_signal(signum)
        return out

    sim.integrator.advance = advance_and_signal
    return sent


@pytest.mark.parametrize("signum", STOP_SIGNALS, ids=[s.name for s in STOP_SIGNALS])
def test_a_signal_at_0_4_orbit_keeps_the_0_4_orbit_and_resumes_bit_for_bit(tmp_path, signum,
                                                                           uninterrupted):
    path = tmp_path / "stopped.h5"
    sim = Simulation(RingConfig(**SIG_CFG))
    sent = _signal_at_orbits(sim, 0.405, signum)  # between two samples
    with pytest.raises(KeyboardInterrupt) as info:
        sim.run(output=path)
    assert info.value.signum == signum and info.value.exit_status == 128 + signum
    ck = _assert_whole(path).checkpoint
    # the step under way when the signal came, not the last cadence checkpoint (t = 0)
    assert ck["t"] == sim.t == pytest.approx(sent[0], abs=1e-12)
    assert 0.405 * TWO_PI <= ck["t"] < 0.41 * TWO_PI
    assert np.array_equal(ck["pos"], sim.pos) and np.array_equal(ck["vel"], sim.vel)
    assert open_run(path).timeseries.t[-1] >= 0.39 * TWO_PI  # its samples are kept too
    resumed = Simulation.resume(path)
    assert resumed.t == ck["t"]  # it goes on from the stop, not from 0
    run = resumed.run()
    _assert_same_run(run, uninterrupted)
    _assert_same_checkpoint(run, uninterrupted)
    assert np.array_equal(run.snapshot_times, uninterrupted.snapshot_times)


# on the command line: slow enough that the bar (updated every 0.2 s) shows 0.40 orbit before
# the checkpoint at 0.5 (about 3 s an orbit on 2 quiet cores, 14 s under load 5), and long
# enough that a faster machine still stops before the end
# 4 orbits: long enough that the run cannot end (at about 100 orbits a minute on an idle
# machine) between the bar's showing 0.4 and the Ctrl-C
CLI_CFG = dict(SIG_CFG, n=400, lx=32.0, ly=32.0, orbits=4.0)
CLI_ARGS = ["--n", "400", "--lx", "32", "--ly", "32", "--rh-ratio", "0.82", "--epsilon", "0.5",
            "--seed", "3", "--integrator", "sei", "--orbits", "4"]


@pytest.fixture(scope="module")
def cli_uninterrupted(tmp_path_factory):
    path = tmp_path_factory.mktemp("default-cadence-cli") / "reference.h5"
    return Simulation(RingConfig(**CLI_CFG)).run(output=path)


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs a pty")
def test_ctrl_c_in_a_terminal_at_0_4_orbit_then_resume(tmp_path, cli_uninterrupted):
    """``ringbox run`` in a terminal (a pty), the default cadences; the terminal's Ctrl-C (the
    byte 0x03, SIGINT to the foreground process group) once its progress bar shows 0.40 orbit;
    exit 130, the committed file holds the run up to there (not the checkpoint at t = 0),
    ``ringbox resume`` continues from that time, and the result is the run that never
    stopped."""
    import pty
    import select

    path = tmp_path / "ctrl-c.h5"
    cmd = [sys.executable, "-m", "ringbox", "run", *CLI_ARGS, "--output", str(path)]
    pid, fd = pty.fork()
    if pid == 0:  # the child: the run, its terminal the pty
        try:
            os.execve(sys.executable, cmd, _env())
        finally:
            os._exit(127)
    out, shown, deadline = b"", None, time.monotonic() + 300
    try:
        while time.monotonic() < deadline:
            if not select.select([fd], [], [], 0.05)[0]:
                continue
            try:
                chunk = os.read(fd, 65536)
            except OSError:  # the run ended and its terminal closed
                break
            if not chunk:
                break
            out += chunk
            times = re.findall(rb"t = ([0-9.]+) / 4\.00 orbits", out[-2000:])
            if shown is None and times and float(times[-1]) >= 0.4:
                shown = float(times[-1])
                os.write(fd, b"\x03")
    finally:
        _, status = os.waitpid(pid, 0)
        os.close(fd)
    text = out.decode(errors="replace")
    assert shown is not None and shown < 4.0, text[-2000:]
    assert os.waitstatus_to_exitcode(status) == 130, text[-2000:]
    assert "ringbox: stopped by SIGINT at t = " in text
    ck = _assert_whole(path).checkpoint
    assert (shown - 0.005) * TWO_PI <= ck["t"] < 4.0 * TWO_PI  # what the bar showed is kept
    assert f"t = {ck['t'] / TWO_PI:.6g} orbits" in text
    r = subprocess.run([sys.executable, "-m", "ringbox", "resume", str(path)], env=_env(),
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert f"from t = {ck['t'] / TWO_PI:.6g} to 4 orbits" in r.stdout
    run = _assert_whole(path)
    _assert_same_run(run, cli_uninterrupted)
    _assert_same_checkpoint(run, cli_uninterrupted)


# --- 4. the progress bar at 80 columns --------------------------------------------------


@pytest.fixture
def clock(monkeypatch):
    """rich's clock and the bar's own, by hand: the ETA and the speed come from the progress
    made between updates."""
    from ringbox.core import progress

    now = [1000.0]
    monkeypatch.setattr("rich.console.monotonic", lambda: now[0])
    monkeypatch.setattr(progress, "time", SimpleNamespace(perf_counter=lambda: now[0]))
    return now


def _rendered(bar, width):
    from rich.console import Console

    console = Console(width=width, file=io.StringIO(), color_system=None)
    console.print(bar.progress.get_renderable())
    return console.file.getvalue().rstrip("\n").splitlines()


@pytest.mark.parametrize("t_end, n, step", [(10.0, 2460, 1e-3), (100.0, 100_000, 1e-4),
                                             (1000.0, 1_000_000, 2e-5)])
def test_the_progress_bar_shows_its_eta_at_80_columns(clock, t_end, n, step):
    from rich.progress import TimeRemainingColumn

    from ringbox.core.progress import RunProgress

    sim = SimpleNamespace(t=0.0, n_steps=0, n=n)
    bar = RunProgress(sim, t_end * TWO_PI)
    try:
        for k in (1, 2):  # two updates 20 s apart: a speed, so an ETA (5.5 to 278 hours)
            clock[0] += 20.0
            sim.t, sim.n_steps = step * k * t_end * TWO_PI, 1000 * k
            bar.update(force=True)
        task = bar.progress.tasks[0]
        eta = TimeRemainingColumn().render(task).plain
        assert re.fullmatch(r"\d+:\d\d:\d\d", eta), eta  # a real estimate, hours long
        when = f"t = {2 * step * t_end:.2f} / {t_end:.2f} orbits"
        lines = _rendered(bar, 80)
        assert len(lines) == 1 and len(lines[0]) <= 80, lines
        assert lines[0].startswith("ringbox ") and "…" not in lines[0], lines
        assert lines[0].rstrip().endswith(eta) and when in lines[0], lines
        assert "orbits/min" in lines[0]  # the speed, shortened, still there at 80
        wide = _rendered(bar, 160)[0]
        assert "particle-steps/s" in wide and wide.rstrip().endswith(eta)
        assert wide.index(" t = ") >= len("ringbox ") + 10  # and a bar between
        narrow = _rendered(bar, 50)[0]  # no room for a bar: the time and the ETA stay whole
        assert narrow.rstrip().endswith(eta) and when in narrow and len(narrow) <= 50
    finally:
        bar.close()
