"""ringbox bench: the table builder, the ratios, the exponent fit, the CLI path (no REBOUND)."""

from __future__ import annotations

import json
import math

import pytest
from click.testing import CliRunner

from ringbox.cli import cli
from ringbox.core.units import T_ORBIT
from ringbox.tools import bench


def _row(code, integrator, gravity, n, s_per_step, steps_per_orbit, cpu_per_wall=1.0):
    return {"code": code, "integrator": integrator, "gravity": gravity, "n": n, "case": "x",
            "steps": 1, "wall_s": s_per_step, "cpu_s": cpu_per_wall * s_per_step,
            "steps_per_orbit": steps_per_orbit, "s_per_step": s_per_step,
            "s_per_orbit": s_per_step * steps_per_orbit,
            "cpu_s_per_orbit": cpu_per_wall * s_per_step * steps_per_orbit,
            "particle_steps_per_s": n / s_per_step}


def test_ratios_are_rebound_over_ringbox_per_orbit():
    # ringbox: 0.01 s/step x 4000 steps = 40 s/orbit, cpu 2x wall (two threads) = 80 cpu s;
    # REBOUND: 0.02 s/step x 1000 = 20 s/orbit, one thread: wall ratio 0.5, cpu ratio 0.25
    rows = [_row("ringbox", "hermite", "tree", 1000, 0.01, 4000, cpu_per_wall=2.0),
            _row("rebound", "sei", "tree", 1000, 0.02, 1000)]
    wall, cpu = bench._ratios(rows, rows[0])
    assert wall == pytest.approx(0.5)
    assert cpu == pytest.approx(0.25)
    text = bench.format_scaling({"rows": rows, "notes": ["hello"]})
    assert "0.50x" in text and "0.25x" in text and "Note: hello" in text
    assert bench._ratios(rows, rows[1]) == (None, None)  # no ratio of REBOUND to itself
    md = bench.format_markdown({"rows": rows})
    assert "| 0.50 | 0.25 |" in md and md.count("\n") == 3


def test_fit_exponent_recovers_a_power_law():
    ns = [2e4, 4e4, 1e5, 1e6]
    rows = [_row("ringbox", "sei", "tree", n, 3e-9 * n**1.3, 1000) for n in ns]
    rows.append(_row("ringbox", "sei", "tree", 1600, 1.0, 1000))  # below FIT_MIN_N: ignored
    assert bench.fit_exponent(rows) == pytest.approx(1.3, abs=1e-9)
    assert bench.fit_exponent(rows[:1]) is None
    assert bench.fit_exponent(rows, key="cpu_s_per_orbit") == pytest.approx(1.3, abs=1e-9)
    # N log N over two points: slope 1 + d ln ln N / d ln N
    two = [_row("ringbox", "sei", "tree", n, 1.0, 1000) for n in (1e4, 1e6)]
    want = 1 + (math.log(math.log(1e6)) - math.log(math.log(1e4))) / math.log(100)
    assert bench.nlogn_exponent(two) == pytest.approx(want)


def test_time_ringbox_sei_and_hermite_tiny():
    _, cfg = bench.case_config(60)
    assert cfg.tau == pytest.approx(bench.SCALED_TAU) and cfg.epsilon == 0.4
    sei = bench.time_ringbox(cfg.replace(integrator="sei"), steps=2, warmup=1)
    assert sei["steps_per_orbit"] == pytest.approx(T_ORBIT / cfg.dt_sei)
    assert sei["s_per_orbit"] == pytest.approx(sei["s_per_step"] * 1000)
    assert sum(sei["profile_s_per_step"].values()) == pytest.approx(sei["s_per_step"])
    assert sei["profile_s_per_step"]["gravity"] > 0
    her = bench.time_ringbox(cfg.replace(integrator="hermite"), steps=2, warmup=1)
    # Hermite's steps are its criterion's: at most dt_max long
    assert her["steps_per_orbit"] >= T_ORBIT / cfg.dt_max
    assert her["profile_s_per_step"]["gravity"] > 0


def test_profile_comes_from_the_simulations_own_timers():
    """The bench profiles with the categories the simulation keeps (no wrapped methods): they
    are exclusive, so over a few steps they add up to the wall time of those steps."""
    import time

    from ringbox.core.simulation import Simulation

    _, cfg = bench.case_config(60, integrator="hermite")
    sim = Simulation(cfg)
    sim.timers.reset()
    t0 = time.perf_counter()
    for _ in range(3):
        bench._advance(sim)
    wall = time.perf_counter() - t0
    seconds = sim.timers.seconds
    assert seconds["gravity"] > 0 and seconds["integrator"] > 0 and seconds["boundaries"] > 0
    assert sum(seconds.values()) == pytest.approx(wall, rel=0.05, abs=2e-3)
    parts = bench.profile(seconds, 3, wall)
    assert set(parts) == {"gravity", "near", "collisions", "update", "integrator"}
    assert sum(parts.values()) == pytest.approx(wall / 3)


def test_missing_harness_skips_the_rebound_column(tmp_path, monkeypatch):
    monkeypatch.setattr(bench, "HARNESS", tmp_path / "absent.py")
    assert "skipped" in bench.rebound_available()
    out = bench.scaling_table([60], steps=1, warmup=0, combos=(("sei", "direct"),))
    assert [r["code"] for r in out["rows"]] == ["ringbox"]
    assert any("REBOUND column skipped" in note for note in out["notes"])


def test_large_n_skips_direct(monkeypatch):
    monkeypatch.setattr(bench, "DIRECT_MAX_PAIRS", 100.0)
    out = bench.scaling_table([60], steps=1, warmup=0, with_rebound=False,
                              combos=(("sei", "direct"),))
    assert out["rows"] == [] and "direct gravity skipped" in out["notes"][0]


def test_cli_bench_help_and_tiny_run(tmp_path, monkeypatch):
    monkeypatch.setattr(bench, "HARNESS", tmp_path / "absent.py")  # as on CI: no REBOUND
    monkeypatch.setattr(bench, "COMBOS", (("hermite", "direct"), ("sei", "tree")))
    runner = CliRunner()
    help_text = runner.invoke(cli, ["bench", "--help"]).output
    for option in ("--quick", "--full", "--json", "--plot"):
        assert option in help_text
    out_json = tmp_path / "b.json"
    r = runner.invoke(cli, ["bench", "--quick", "--n", "60", "--steps", "1", "--json",
                            str(out_json)], catch_exceptions=False)
    assert r.exit_code == 0, r.output
    assert "REBOUND column skipped" in r.output and "pairs/s" in r.output
    data = json.loads(out_json.read_text())
    assert {(x["integrator"], x["gravity"]) for x in data["rows"]} == {("hermite", "direct"),
                                                                       ("sei", "tree")}
    assert all(math.isfinite(x["s_per_orbit"]) for x in data["rows"])
    assert all(len(x["s_per_orbit_runs"]) == 1 for x in data["rows"])  # default: one round


def test_cli_bench_rejects_bad_sizes():
    r = CliRunner().invoke(cli, ["bench", "--n", "abc"])
    assert r.exit_code == 2 and "ringbox: error: --n must be" in r.output


def test_plot_writes_a_png(tmp_path):
    rows = [_row("ringbox", "sei", "tree", n, 1e-6 * n, 1000) for n in (2e4, 1e5)]
    rows.append(_row("rebound", "sei", "tree", 2e4, 0.03, 1000))
    bench.plot_scaling({"rows": rows, "notes": []}, tmp_path / "p.png")
    assert (tmp_path / "p.png").read_bytes()[:4] == b"\x89PNG"


def test_median_run_keeps_the_middle_round():
    runs = [{"s_per_orbit": x, "tag": i} for i, x in enumerate((3.0, 1.0, 2.0))]
    med = bench._median_run(runs + [{"error": "x"}])
    assert med["tag"] == 2 and med["s_per_orbit_runs"] == [3.0, 1.0, 2.0]
    assert bench._median_run(runs[:2])["s_per_orbit"] == 1.0  # even count: the lower middle


def test_repeats_give_one_row_per_code(tmp_path, monkeypatch):
    monkeypatch.setattr(bench, "HARNESS", tmp_path / "absent.py")
    out = bench.scaling_table([60], steps=1, warmup=0, combos=(("sei", "direct"),), repeats=2)
    assert len(out["rows"]) == 1 and len(out["rows"][0]["s_per_orbit_runs"]) == 2


def test_cli_bench_viscosity_times_runs_with_and_without_it(tmp_path, monkeypatch):
    """``ringbox bench --viscosity``: one row per N and method, the ratio of the medians."""
    monkeypatch.setattr(bench, "TRANSPORT_COMBOS", (("sei", "tree"),))
    calls = []
    real = bench.time_run

    def counting(cfg, path):
        calls.append(cfg.record_viscosity)
        return real(cfg, path)

    monkeypatch.setattr(bench, "time_run", counting)
    out_json = tmp_path / "v.json"
    r = CliRunner().invoke(cli, ["bench", "--viscosity", "--n", "80", "--repeats", "2",
                                 "--json", str(out_json)], catch_exceptions=False)
    assert r.exit_code == 0, r.output
    assert "record_viscosity on / off" in r.output
    (row,) = json.loads(out_json.read_text())["transport"]
    assert row["ratio"] == pytest.approx(row["s_per_orbit_on"] / row["s_per_orbit_off"])
    assert calls == [True, False] * 3  # an untimed round, then two timed ones, interleaved
    assert 0 <= row["transport_share"] < 1


def test_large_rows_are_full_sei_steps_of_each_method():
    """--full's N 1e6 rows (time_large): one full SEI step per method at the case's
    parameters, with the step's parts (collisions among them), in the fit with the other N."""
    rows = bench.time_large(300, combos=(("sei", "tree"), ("sei", "tree32")))
    assert [(r["integrator"], r["gravity"], r["n"], r["steps"]) for r in rows] == \
        [("sei", "tree", 300, 1), ("sei", "tree32", 300, 1)]
    for r in rows:
        assert r["s_per_step"] > 0 and r["profile_s_per_step"]["gravity"] > 0
        assert "collisions" in r["profile_s_per_step"]
    fit_rows = [_row("ringbox", "sei", "tree", n, 1e-6 * n, 1000) for n in (2e4, 1e5)]
    fit_rows.append(_row("ringbox", "sei", "tree", 1e6, 1e-6 * 1e6 * 4, 1000))
    assert bench.fit_exponent(fit_rows) > 1.1  # the 1e6 point counts
