"""ringbox reproduce's seed ensembles (a row made of several seeds' runs, its error of the mean
the seeds' spread) and --fastest (each run by the fastest validated method at its N)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from click.testing import CliRunner

from ringbox.cli import cli
from ringbox.core.runfile import open_run
from ringbox.paper import experiments as E
from ringbox.paper import reproduce as R
from ringbox.paper.experiments import Experiment, Reference, RunSpec
from ringbox.paper.summary import ensemble_summary, summarize
from ringbox.tools.sweep import run_task

TINY = dict(n=200, lx=30.0, ly=30.0, orbits=0.04, snapshot_every=0.02, checkpoint_every=0.02,
            integrator="sei", seed=3)


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


def test_ensemble_summary_means_the_seeds_and_takes_their_spread_as_the_error():
    seeds = {"a": {"n": 10, "vx_rms": 1.0, "vx_rms_err": 0.01, "vx_rms_fluct": 0.3,
                   "lambda_ob": 4.0, "lambda_ob_err": 0.1, "label": "x", "notes": {}},
             "a_seed2": {"n": 10, "vx_rms": 2.0, "vx_rms_err": 0.02, "vx_rms_fluct": 0.5,
                         "lambda_ob": None, "lambda_ob_err": None, "label": "y",
                         "notes": {"lambda_ob": "no wakes"}},
             "a_seed3": {"n": 10, "vx_rms": 4.5, "vx_rms_err": 0.03, "vx_rms_fluct": 0.4,
                         "lambda_ob": 6.0, "lambda_ob_err": 0.2, "label": "z", "notes": {}}}
    out = ensemble_summary(seeds)
    vx = [1.0, 2.0, 4.5]
    assert out["vx_rms"] == pytest.approx(np.mean(vx))
    # the spread over seeds, not the runs' own errors (0.01-0.03)
    assert out["vx_rms_err"] == pytest.approx(np.std(vx, ddof=1) / math.sqrt(3))
    assert out["vx_rms_fluct"] == pytest.approx(0.4)
    assert out["n"] == 10 and isinstance(out["n"], int) and out["label"] == "x"
    assert out["lambda_ob"] is None and out["lambda_ob_err"] is None
    assert "not measured in every seed (2 of 3)" in out["notes"]["lambda_ob"]
    assert out["n_seeds"] == 3 and out["seeds"] == seeds
    assert seeds["a"]["notes"] == {}  # the seeds' own summaries are not changed
    one = {"a": seeds["a"]}
    assert ensemble_summary(one) is seeds["a"]


def test_table3_small_rows_are_four_seeds_and_the_large_ones_one():
    exp = E.get("table3")
    seeds = {r.name: r.seeds for r in exp.runs}
    assert seeds == {"n2460": 4, "n5054": 4, "n10696": 1, "n21290": 1, "n42780": 1}
    stems = [stem for stem, _, _ in exp.files()]
    assert stems[:4] == ["n2460", "n2460_seed2", "n2460_seed3", "n2460_seed4"]
    assert len(stems) == 11 and len(R.tasks(exp, "d")) == 11
    by_stem = {stem: inputs for stem, _, inputs in exp.files()}
    assert [by_stem[f"n5054{s}"]["seed"] for s in ("", "_seed2", "_seed3", "_seed4")] == [
        1, 2, 3, 4]
    assert exp.row_of("n5054_seed3").name == "n5054"
    # the quick version keeps the ensembles (its rows are the full rows, scaled)
    assert [r.seeds for r in E.get("table3", quick=True).runs] == [4, 4, 1, 1, 1]


def test_fastest_is_float32_direct_sei_below_the_crossover_and_the_tree_above():
    assert E.fastest_method(E.TREE_FASTER_N - 1) == dict(
        integrator="sei", gravity="direct", gravity_precision="float32")
    assert E.fastest_method(E.TREE_FASTER_N) == dict(
        integrator="sei", gravity="tree", gravity_precision="float64")
    exp = E.get("table3", fastest=True)
    methods = {r.name: (r.config.integrator, r.config.gravity, r.config.gravity_precision)
               for r in exp.runs}
    assert methods["n21290"] == ("sei", "direct", "float32")
    assert methods["n42780"] == ("sei", "tree", "float64")
    assert exp.command == "--fastest" and R.default_out(exp).name == "table3-fastest"
    assert R.default_out(E.get("table3", quick=True, fastest=True)).name == (
        "table3-fastest-quick")
    assert any(n.startswith("Method: the fastest validated method") for n in exp.notes)
    with pytest.raises(E.ConfigError, match="--fastest chooses the method of every run"):
        E.get("table3", fastest=True, gravity="tree")


def test_fastest_with_another_method_option_is_one_error_line():
    result = invoke("reproduce", "table3", "--fastest", "--integrator", "sei", "--no-run")
    assert result.exit_code == 2
    assert "--fastest chooses the method of every run; not with --integrator" in result.stderr


def test_a_row_of_seeds_is_reported_as_their_mean_with_their_spread(tmp_path, monkeypatch):
    ref = Reference(1.0, 0.1)
    exp = Experiment("seeded", "one row of three seeds", (
        RunSpec("a", TINY, {"k": 0}, {"vx_rms": ref}, seeds=3),
        RunSpec("b", dict(TINY, seed=1), {"k": 1}, {"vx_rms": ref})), ("vx_rms",), "k",
        t_min_orbits=0.0)
    monkeypatch.setitem(E.EXPERIMENTS, "seeded", lambda: exp)
    for task in R.tasks(exp, tmp_path)[:2]:  # two of a's three seeds, b not at all
        run_task(str(task.path), task.inputs)
    assert sorted(p.name for p in tmp_path.glob("*.h5")) == ["a.h5", "a_seed4.h5"]
    assert [open_run(tmp_path / f"{s}.h5").config["seed"] for s in ("a", "a_seed4")] == [3, 4]
    result = invoke("reproduce", "seeded", "--no-run", "--out", tmp_path)
    assert result.exit_code == 0, result.output
    report = (tmp_path / "report.md").read_text()
    assert "2 of 4 runs are not finished (a_seed5: missing, not measured; b: missing" in report
    assert "| a (2 seeds) |" in report  # the seeds measured so far
    for task in R.tasks(exp, tmp_path)[2:]:
        run_task(str(task.path), task.inputs)
    result = invoke("reproduce", "seeded", "--no-run", "--out", tmp_path)
    assert result.exit_code == 0, result.output
    rows = {r["run"]: r for r in json.loads((tmp_path / "results.json").read_text())}
    own = [summarize(tmp_path / f"{s}.h5", 0.0)["vx_rms"] for s in ("a", "a_seed4", "a_seed5")]
    assert len(set(own)) == 3  # the seeds made different runs
    a = rows["a"]
    assert a["status"] == "finished" and a["n_seeds"] == 3
    assert a["seed_values"] == dict(zip(("a", "a_seed4", "a_seed5"), own, strict=True))
    assert a["value"] == pytest.approx(np.mean(own))
    assert a["value_err_mean"] == pytest.approx(np.std(own, ddof=1) / math.sqrt(3))
    # the paper's one run: its error of the mean assumed from one run's, the spread itself
    assert a["paper_err_mean"] == pytest.approx(
        0.1 * np.std(own, ddof=1) / a["value_err"])
    assert rows["b"]["n_seeds"] == 1 and rows["b"]["seed_values"] is None
    report = (tmp_path / "report.md").read_text()
    assert "| a (3 seeds) |" in report and "| a_seed5 | 200 |" in report
    assert f"- a vx_rms: a {own[0]:.4g}, a_seed4 {own[1]:.4g}" in report
    summaries = json.loads((tmp_path / "summaries.json").read_text())
    assert set(summaries["a"]["seeds"]) == {"a", "a_seed4", "a_seed5"}
