"""Runaway states: overlaps past the stop depth or a non-finite state stop the run with the last
good state committed; overlaps past the warning depth are recorded and said, and the run goes on.

The cases are the issue's (SEI with dt_sei = 3.14, at tau 3.5, at rh_ratio 1.2), measured in
docs/validation/runaway.md; the last test holds the two depths to the committed runs they were
chosen from.
"""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from test_resume import _assert_same_checkpoint, _assert_same_run, _env

from ringbox import RingConfig, Simulation, open_run
from ringbox.core import runaway
from ringbox.core.runaway import OVERLAP_STOP, OVERLAP_WARN, RunawayError, RunawayWarning

TWO_PI = 2.0 * math.pi
DOCS = Path(__file__).parents[1] / "docs"
# one collision check a step, as the cases were reported (four let dt_sei = 3.14 run on)
CADENCES = dict(sample_every=0.016, checkpoint_every=0.05, snapshot_every=0.05, seed=1,
                collision_checks=1)

# the runaways: each passes the stop depth within its first 0.05 orbit
RUNAWAYS = {
    "dt_sei-3.14": dict(n=300, lx=30.0, ly=30.0, integrator="sei", dt_sei=3.14, orbits=1.0),
    "tau-3.5": dict(tau=3.5, lx=20.0, ly=20.0, integrator="sei", orbits=0.05),
    "rh_ratio-1.2": dict(tau=1.2, rh_ratio=1.2, lx=30.0, ly=30.0, integrator="sei",
                         orbits=0.05),
}
# overlaps past the warning depth, not the stop depth (0.31 of a diameter at 0.07 orbit)
WARNS = dict(n=300, lx=30.0, ly=30.0, integrator="sei", dt_sei=TWO_PI / 200, orbits=0.16,
             sample_every=0.016, checkpoint_every=0.08, snapshot_every=0.08, seed=2,
             collision_checks=1)


def _files_rows_and_snapshots_end_at(run, t_good, t_bad):
    ts = run.timeseries
    assert ts.n_rows and ts.t[-1] <= t_good and np.all(ts.max_overlap <= OVERLAP_STOP)
    assert np.all(run.snapshot_times[:-1] <= t_good) and run.snapshot_times[-1] == t_bad


# the runaways warn on their way (RunawayWarning), rh_ratio 1.2 when configured (RingboxWarning)
@pytest.mark.filterwarnings("ignore::UserWarning")
@pytest.mark.parametrize("case", list(RUNAWAYS))
def test_overlaps_past_the_stop_depth_stop_with_the_last_good_state(tmp_path, case,
                                                                    monkeypatch):
    cfg = RingConfig(**CADENCES, **RUNAWAYS[case])
    path = tmp_path / "runaway.h5"
    sim = Simulation(cfg)
    with pytest.raises(RunawayError) as info:
        sim.run(output=path)
    e = info.value
    assert e.kind == "overlap" and e.depth > OVERLAP_STOP and e.t > e.t_good == sim.t
    message = str(e)
    for words in (f"{e.depth:.3g} of a diameter", f"{e.step:.4g} 1/Omega", "too large",
                  "lower dt_sei", f"t = {e.t_good / TWO_PI:.6g} orbits", str(path)):
        assert words in message, (words, message)
    # SEI's other remedy: more collision checks a step (Hermite has none to raise)
    assert ("raise collision_checks (now 1, at most" in message) == (cfg.integrator == "sei")
    # committed: the checkpoint of the last good state (the step that ran away was not taken),
    # the rows up to it, and a snapshot of the state that ran away
    run = open_run(path)
    ck = run.checkpoint
    assert ck["t"] == sim.t and ck["n_steps"] == sim.n_steps
    assert np.array_equal(ck["pos"], sim.pos) and np.array_equal(ck["vel"], sim.vel)
    _files_rows_and_snapshots_end_at(run, e.t_good, e.t)
    assert [w["kind"] for w in ck["warnings"]][-1] == "runaway"
    assert ck["warnings"][-1]["message"] == message
    # nothing lost: with the check off, the checkpoint goes on as the run that never stopped
    monkeypatch.setattr(runaway, "OVERLAP_STOP", math.inf)
    ref = Simulation(cfg).run(output=tmp_path / "unchecked.h5")
    assert ref.timeseries.max_overlap.max() > OVERLAP_STOP  # what the stop spared
    resumed = Simulation.resume(path).run()
    _assert_same_run(resumed, ref)
    _assert_same_checkpoint(resumed, ref)


def test_a_non_finite_state_stops_with_the_last_good_state(tmp_path):
    cfg = RingConfig(**CADENCES, n=200, lx=30.0, ly=30.0, orbits=0.05)
    path = tmp_path / "nan.h5"
    sim = Simulation(cfg)
    advance, calls = sim.integrator.advance, [0]

    def advance_to_nan(state, h, prep, collide=None):  # a fault: one coordinate lost
        x1, v1, g1, jg1 = advance(state, h, prep, collide)
        calls[0] += 1
        if calls[0] == 30:
            v1[7, 2] = np.inf
        return x1, v1, g1, jg1

    sim.integrator.advance = advance_to_nan
    with pytest.raises(RunawayError) as info:
        sim.run(output=path)
    e = info.value
    assert e.kind == "non-finite" and math.isnan(e.depth) and sim.n_steps == 29
    assert "non-finite" in str(e) and "lower eta_coll" in str(e)
    run = open_run(path)
    assert run.checkpoint["n_steps"] == 29 and np.isfinite(run.checkpoint["vel"]).all()
    _files_rows_and_snapshots_end_at(run, e.t_good, e.t)
    assert not np.isfinite(run.snapshot(-1).vel).all()


def test_overlaps_past_the_warning_depth_are_recorded_and_the_run_goes_on(tmp_path):
    path = tmp_path / "warned.h5"
    sim = Simulation(RingConfig(**WARNS))
    with pytest.warns(RunawayWarning, match="the step is too large for the density"):
        run = sim.run(output=path)
    deepest = run.timeseries.max_overlap
    assert OVERLAP_WARN < deepest.max() <= OVERLAP_STOP  # the case
    [w] = sim.warnings
    assert w["kind"] == "overlap" and OVERLAP_WARN < w["depth"] <= deepest.max()
    first = int(np.argmax(deepest > OVERLAP_WARN))  # the row whose steps include it
    assert run.timeseries.t[first - 1] < w["t"] <= run.timeseries.t[first]
    assert run.checkpoint["warnings"] == [w]
    # kept across a stop and a resume, and not repeated
    part = tmp_path / "part.h5"
    with pytest.warns(RunawayWarning):
        Simulation(RingConfig(**WARNS)).run(output=part, orbits=0.08)
    assert open_run(part).checkpoint["warnings"] == [w]
    resumed = Simulation.resume(part)
    assert resumed.warnings == [w]
    with warnings.catch_warnings():
        warnings.simplefilter("error", RunawayWarning)  # said once per run, not again
        resumed_run = resumed.run(orbits=WARNS["orbits"])
    _assert_same_checkpoint(resumed_run, run)


def _cli(tmp_path, cfg: dict, name: str):
    toml = tmp_path / f"{name}.toml"
    toml.write_text("".join(f"{k} = {json.dumps(v)}\n" for k, v in cfg.items()))
    out = tmp_path / f"{name}.h5"
    r = subprocess.run([sys.executable, "-m", "ringbox", "run", str(toml), "--output", str(out)],
                       env=_env(), capture_output=True, text=True, timeout=600)
    lines = r.stderr.strip("\n").splitlines()
    assert "Traceback" not in r.stderr, r.stderr
    # what is not the progress bar's remains (one line, "ringbox ...")
    return r, [line for line in lines if line.startswith("ringbox:")], out


def test_the_command_line_says_a_runaway_in_one_line_exit_3(tmp_path):
    cfg = dict(CADENCES, **RUNAWAYS["dt_sei-3.14"])
    r, lines, out = _cli(tmp_path, cfg, "runaway")
    assert r.returncode == 3, r.stderr
    # one line, after the warning its first deep overlaps may have given
    assert all(line.startswith("ringbox: warning: ") for line in lines[:-1]), r.stderr
    assert re.fullmatch(r"ringbox: error: the run ran away at t = \S+ orbits: .* lower dt_sei .*"
                        r"and a snapshot of the one that ran away\.", lines[-1]), lines[-1]
    assert open_run(out).checkpoint["warnings"][-1]["kind"] == "runaway"
    assert not out.with_suffix(".png").exists()


def test_the_command_line_shows_a_warning_in_one_line_and_exits_0(tmp_path):
    r, lines, out = _cli(tmp_path, WARNS, "warned")
    assert r.returncode == 0, r.stderr
    [warning] = lines
    assert warning == f"ringbox: warning: {open_run(out).checkpoint['warnings'][0]['message']}"


# --- the depths against the committed runs they were chosen from ---------------------------


def _deepest_in_reports() -> dict[str, float]:
    """The 'deepest overlap' column of every reproduction report (ringbox runs, in %)."""
    found = {}
    for report in sorted((DOCS / "reproduction").glob("*/report.md")):
        col = None
        for line in report.read_text().splitlines():
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            if "deepest overlap" in cells:
                col = cells.index("deepest overlap")
            elif col is not None and len(cells) > col and cells[col].endswith("%"):
                found[f"{report.parent.name}/{cells[0]}"] = float(cells[col][:-1]) / 100
            elif not line.startswith("|"):
                col = None
    return found


def _deepest_in_validation() -> tuple[dict[str, float], dict[str, float]]:
    """ringbox's deepest overlaps in docs/validation (REBOUND's left out: it removes no
    overlap): (production steps, the SEI step study's)."""
    production = {}
    for r in json.loads((DOCS / "validation" / "accuracy.json").read_text())["runs"]:
        if "REBOUND" not in r["method"]:
            production[f"accuracy/{r['case']}/{r['method']}/{r['seed']}"] = r["max_overlap"]
    for r in json.loads((DOCS / "validation" / "sei_table1.json").read_text()):
        if "REBOUND" not in r["integrator"]:
            production[f"sei_table1/{r['integrator']}/{r['step']}/{r['seed']}"] = r["max_overlap"]
    study = {f"sei_dt/k={r['k']}": r["max_overlap"]
             for r in json.loads((DOCS / "validation" / "sei_dt.json").read_text())}
    return production, study


def test_no_committed_run_would_stop_and_no_production_run_would_warn():
    production, study = _deepest_in_validation()
    production.update(_deepest_in_reports())
    assert len(production) > 60 and len(study) == 5  # every table was read
    assert max(production.values()) < OVERLAP_WARN, max(production.items(), key=lambda kv: kv[1])
    assert max(study.values()) > OVERLAP_WARN  # the too-coarse step of the study warns
    assert max({**production, **study}.values()) < OVERLAP_STOP
