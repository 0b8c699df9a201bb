"""``ringbox sweep`` and ``tools.sweep``'s grids: a GRID.toml's runs, their files, resuming, the
summary table, the figure, the errors; and sweep()'s results and progress label (issue 16)."""

from __future__ import annotations

import csv
import json

import numba
import pytest
from click.testing import CliRunner

from ringbox import RingConfig, Simulation
from ringbox import plots as P
from ringbox.cli import cli
from ringbox.paper.summary import KEYS
from ringbox.tools import sweep as S

# a run of a few hundredths of an orbit: seconds, with a timeseries and snapshots to summarize
BASE = dict(n=60, lx=20.0, ly=20.0, integrator="sei", orbits=0.04, snapshot_every=0.01,
            checkpoint_every=0.02)
GRID_TOML = """\
n = 60
lx = 20.0
ly = 20.0
integrator = "sei"
orbits = 0.04
snapshot_every = 0.01
checkpoint_every = 0.02

[grid]
epsilon = [0.3, 0.6]
rh_ratio = [0.7, 0.82]
"""


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


class _Future:
    """A task run at once, in this process."""

    def __init__(self, fn, args, key):
        self.key = key
        try:
            self._value, self._error = fn(*args), None
        except Exception as e:  # noqa: BLE001 - handed back as dask's future would
            self._value, self._error = None, e

    def done(self):
        return True

    def result(self):
        if self._error is not None:
            raise self._error
        return self._value


class _Client:
    """A stand-in dask client with one worker thread that runs each task as it is submitted;
    it counts the tasks."""

    submitted: list

    def __init__(self):
        self.submitted = []

    def submit(self, fn, *args, pure=True, key=None):
        self.submitted.append(key)
        return _Future(fn, args, key)

    def nthreads(self):
        return {"w": 1}

    def processing(self):
        return {"w": []}

    def close(self):
        pass


@pytest.fixture
def local(monkeypatch):
    """sweep() on a stand-in client in this process (no cluster to start: fast); run_task sets
    one numba thread, which is restored."""
    client = _Client()
    monkeypatch.setattr(S, "_client", lambda scheduler, n_workers: (client, None))
    monkeypatch.setattr(S, "POLL_S", 0.0)
    monkeypatch.setenv("NUMBA_NUM_THREADS", str(numba.config.NUMBA_NUM_THREADS))
    threads = numba.get_num_threads()
    yield client
    numba.set_num_threads(threads)


@pytest.fixture
def grid_file(tmp_path):
    path = tmp_path / "g.toml"
    path.write_text(GRID_TOML)
    return path


# --- the grid -------------------------------------------------------------------------------


def test_a_grid_is_the_cartesian_product_and_runs_add_to_it():
    grid = S.Grid.from_mapping({**BASE, "grid": {"epsilon": [0.3, 0.6], "seed": [1, 2, 3]},
                                "runs": [{"epsilon": 0.9, "rh_ratio": 0.7}]})
    assert grid.params == ("epsilon", "seed", "rh_ratio")
    names = [r.name for r in grid.runs]
    assert names[:3] == ["epsilon0.3_seed1_rh_ratio0.82", "epsilon0.3_seed2_rh_ratio0.82",
                         "epsilon0.3_seed3_rh_ratio0.82"]  # the first key varies slowest
    assert len(names) == 7 and len(set(names)) == 7
    # a [[runs]] entry leaves seed out: RingConfig's default; the grid leaves rh_ratio out
    assert grid.runs[-1].values == {"epsilon": 0.9, "seed": 1, "rh_ratio": 0.7}
    assert grid.runs[-1].name == "epsilon0.9_seed1_rh_ratio0.7"
    assert grid.runs[4].config == RingConfig(**BASE, epsilon=0.6, seed=2)
    tasks = grid.tasks("/d")
    assert [t.path.name for t in tasks] == [f"{n}.h5" for n in names]
    assert tasks[-1].inputs == {**BASE, "epsilon": 0.9, "rh_ratio": 0.7}


def test_the_examples_parse():
    """The example of ``ringbox sweep --help`` and examples/grid.toml are valid grids."""
    from pathlib import Path

    from ringbox.core.config import parse_toml

    text = invoke("sweep", "--help").output
    block = text[text.index("n = 400"):text.index("Each run is its own file")]
    grid = S.Grid.from_mapping(parse_toml("\n".join(line.strip() for line in
                                                     block.splitlines())))
    assert len(grid.runs) == 5 and grid.runs[-1].name == "epsilon0.9_rh_ratio1.0"
    example = S.Grid.from_toml(Path(__file__).parents[1] / "examples" / "grid.toml")
    assert example.params == ("tau", "epsilon") and len(example.runs) == 6
    assert {r.config.integrator for r in example.runs} == {"sei"}


def test_names_spell_each_value_so_that_close_values_differ():
    grid = S.Grid.from_mapping({**BASE, "grid": {"dt_sei": [1e-5, 0.00630000001],
                                                 "collisions": [True, False],
                                                 "gravity": ["direct", "none"]}})
    assert [r.name for r in grid.runs][:2] == ["dt_sei1e-05_collisionstrue_gravitydirect",
                                               "dt_sei1e-05_collisionstrue_gravitynone"]
    assert grid.runs[-1].name == "dt_sei0.00630000001_collisionsfalse_gravitynone"


@pytest.mark.parametrize("grid, fragment", [
    ({**BASE, "bogus": 1, "grid": {"epsilon": [0.3]}}, "Unknown key 'bogus'"),
    ({**BASE, "grid": {"physical": [1]}}, "'physical' of the grid is not a RingConfig key"),
    ({**BASE, "grid": {"derived": ["n"]}}, "'derived' of the grid is not a RingConfig key"),
    ({**BASE}, "has no runs"),
    ({**BASE, "grid": {}}, "has no runs"),
    ({**BASE, "grid": {"epsilon": []}}, "epsilon is an empty list"),
    ({**BASE, "grid": {"epsilon": 0.3}}, "epsilon must be a list of values"),
    ({**BASE, "grid": [1, 2]}, "must be a table of lists"),
    ({**BASE, "runs": {"epsilon": 0.3}}, "must be an array of tables"),
    ({**BASE, "runs": [{"epsilon": 0.3, "nope": 1}]}, "entry 1 of the grid has 'nope'"),
    ({**BASE, "grid": {"n": [10, 20]}}, "n is given both as a base value and in [grid]"),
    ({**BASE, "grid": {"epsilon": [0.3, 3.0]}},
     "The run epsilon3.0 of the grid: epsilon must be in [0, 1], got 3.0."),
    ({**BASE, "grid": {"epsilon": [0.3]}, "runs": [{"epsilon": 0.3}]},
     "names the run epsilon0.3 twice"),
    ({**BASE, "grid": {"epsilon": [[0.3]]}}, "a swept value must be a number"),
])
def test_a_bad_grid_is_one_sentence_naming_what_is_wrong(grid, fragment):
    with pytest.raises(S.ConfigError) as e:
        S.Grid.from_mapping(grid)
    assert fragment in str(e.value)
    assert str(e.value).endswith(".") and "\n" not in str(e.value)


def test_a_file_made_with_another_restitution_law_is_not_taken_for_the_asked_run(tmp_path):
    """PINNED covers every input of the trajectory, so a user's grid over restitution_vc (or
    sizes) never reuses a file of another value."""
    cfg = RingConfig(**BASE, restitution="bridges", restitution_vc=0.1)
    Simulation(cfg).run(output=tmp_path / "a.h5")
    assert S.status(tmp_path / "a.h5", cfg) == "finished"
    for other in (dict(restitution_vc=0.2), dict(restitution="power"),
                  dict(size_distribution="power", size_ratio=3.0)):
        with pytest.raises(S.MismatchError, match=f"{next(iter(other))} "):
            S.status(tmp_path / "a.h5", cfg.replace(**other))


# --- sweep(): results and the progress label (failing before the fix) -----------------------


def test_sweep_says_finished_for_the_runs_it_has_just_made_and_what_it_found(tmp_path, local):
    tasks = [S.Task(name, tmp_path / f"{name}.h5", dict(BASE, seed=seed))
             for name, seed in (("a", 1), ("b", 2))]
    Simulation(RingConfig(**dict(BASE, seed=2, orbits=0.02))).run(output=tmp_path / "b.h5")
    done = S.sweep(tasks, progress=False)
    assert {k: (v["status"], v["before"]) for k, v in done.items()} == {
        "a": ("finished", "missing"), "b": ("finished", "partial")}
    assert all(v["wall_s"] > 0 for v in done.values())
    assert len(local.submitted) == 2
    again = S.sweep(tasks, progress=False)
    assert {k: (v["status"], v["before"], v["wall_s"]) for k, v in again.items()} == {
        "a": ("finished", "finished", 0.0), "b": ("finished", "finished", 0.0)}
    assert len(local.submitted) == 2  # nothing submitted the second time


@pytest.mark.parametrize("progress, shown", [(True, "ringbox sweep"),
                                             ("ringbox reproduce table1",
                                              "ringbox reproduce table1"),
                                             ("[red]{task.id}[/]", "[red]{task.id}[/]")])
def test_the_progress_display_names_what_runs(tmp_path, local, capsys, progress, shown):
    S.sweep([S.Task("a", tmp_path / "a.h5", BASE)], progress=progress)
    err = capsys.readouterr().err
    assert shown in err and "1 done" in err
    if progress is True:
        assert "reproduce" not in err


def test_reproduce_names_itself_in_the_display_and_counts_what_it_made(tmp_path, monkeypatch):
    from ringbox.paper import experiments as E
    from ringbox.paper import reproduce as R
    from ringbox.paper.experiments import Experiment, Reference, RunSpec

    exp = Experiment("tiny", "two tiny runs", tuple(
        RunSpec(name, BASE, {"k": k}, {"vx_rms": Reference(1.0, 0.1)})
        for k, name in enumerate("ab")), ("vx_rms",), "k")
    monkeypatch.setitem(E.EXPERIMENTS, "tiny", lambda: exp)
    seen = {}

    def fake_sweep(tasks, *, scheduler=None, n_workers=None, progress=True):
        seen["progress"] = progress
        out = {}
        for t in tasks:
            before = S.status(t.path, RingConfig(**t.inputs))
            if before != "finished":
                Simulation(RingConfig(**t.inputs)).run(output=t.path, force=True)
            out[t.name] = {"status": "finished", "before": before, "wall_s": 0.0}
        return out

    monkeypatch.setattr(R, "sweep", fake_sweep)
    result = invoke("reproduce", "tiny", "--out", tmp_path)
    assert result.exit_code == 0, result.output
    assert seen["progress"] == "ringbox reproduce tiny"
    assert "runs: 0 already finished; made: a, b; resumed: none" in result.stderr
    again = invoke("reproduce", "tiny", "--out", tmp_path)
    assert "runs: 2 already finished; made: none; resumed: none" in again.stderr


# --- ringbox sweep --------------------------------------------------------------------------


def test_sweep_runs_the_grid_tabulates_and_plots(tmp_path, grid_file, local):
    out = tmp_path / "d"
    result = invoke("sweep", grid_file, "--out", out, "--plot", "vx_rms:epsilon",
                    "--plot", "Q:rh_ratio")
    assert result.exit_code == 0, result.output
    names = ["epsilon0.3_rh_ratio0.7", "epsilon0.3_rh_ratio0.82", "epsilon0.6_rh_ratio0.7",
             "epsilon0.6_rh_ratio0.82"]
    assert f"made: {', '.join(names)}; resumed: none" in result.stderr
    assert "ringbox sweep g.toml" in result.stderr
    for name in names:
        assert S.status(out / f"{name}.h5", RingConfig(**BASE, epsilon=float(name[7:10]),
                                                        rh_ratio=float(name[20:]))) == "finished"
    with open(out / "summary.csv") as fh:
        rows = list(csv.DictReader(fh))
    header = next(csv.reader(open(out / "summary.csv")))
    assert header[:4] == ["run", "status", "epsilon", "rh_ratio"]
    # swept epsilon and rh_ratio are the asked values; the summary's are <key>_summary
    assert "epsilon_summary" in header and "rh_ratio_summary" in header and "vx_rms" in header
    assert len(header) == 4 + len(KEYS) + 1 and header[-1] == "notes"
    assert [r["run"] for r in rows] == names and {r["status"] for r in rows} == {"finished"}
    from ringbox.paper.summary import summarize

    d = summarize(out / f"{names[2]}.h5")
    assert float(rows[2]["vx_rms"]) == pytest.approx(d["vx_rms"], rel=1e-12)
    assert float(rows[2]["Q"]) == pytest.approx(d["Q"], rel=1e-12)
    assert int(rows[2]["n"]) == 60 and rows[2]["epsilon"] == "0.6"
    assert f"table:   {out / 'summary.csv'}" in result.stdout
    for png in ("vx_rms-vs-epsilon.png", "Q-vs-rh_ratio.png"):
        assert f"figure:  {out / png}" in result.stdout
        assert (out / png).read_bytes()[:4] == b"\x89PNG"
    cache = json.loads((out / S.SUMMARY_CACHE).read_text())
    assert set(cache) == set(names)


def test_sweep_again_skips_finished_runs_reuses_their_summaries_and_resumes_the_others(
        tmp_path, grid_file, local, monkeypatch):
    out = tmp_path / "d"
    assert invoke("sweep", grid_file, "--out", out).exit_code == 0
    first = (out / "summary.csv").read_text()
    # one run more
    grid_file.write_text(GRID_TOML + "\n[[runs]]\nepsilon = 0.9\n")
    import ringbox.paper.summary as summary

    made = []
    real = summary.summarize

    def counting(path, *args, **kwargs):
        made.append(path.name)
        return real(path, *args, **kwargs)

    monkeypatch.setattr(summary, "summarize", counting)
    again = invoke("sweep", grid_file, "--out", out, "--csv", tmp_path / "t.csv")
    assert again.exit_code == 0, again.output
    assert "runs: 4 already finished; made: epsilon0.9_rh_ratio0.82; resumed: none" in \
        again.stderr
    assert made == ["epsilon0.9_rh_ratio0.82.h5"]  # the others' summaries from the cache
    table = (tmp_path / "t.csv").read_text()
    assert table.splitlines()[:5] == first.splitlines()[:5]
    assert table.splitlines()[5].startswith("epsilon0.9_rh_ratio0.82,finished,0.9,0.82,")
    # a partial file (killed, or made to an earlier end) is resumed, not made again
    cfg = RingConfig(**BASE, epsilon=0.3, rh_ratio=0.7)
    Simulation(cfg.replace(orbits=0.02)).run(output=out / "epsilon0.3_rh_ratio0.7.h5",
                                            force=True)
    third = invoke("sweep", grid_file, "--out", out)
    assert "made: none; resumed: epsilon0.3_rh_ratio0.7" in third.stderr
    assert made[-1] == "epsilon0.3_rh_ratio0.7.h5"  # changed: summarized again


def test_no_run_tabulates_what_is_there(tmp_path, grid_file, local):
    out = tmp_path / "d"
    empty = invoke("sweep", grid_file, "--out", out, "--no-run")
    assert not out.exists()
    out.mkdir()
    assert empty.exit_code == 2 and "none of the 4 run files is in" in empty.stderr
    Simulation(RingConfig(**BASE, epsilon=0.6, rh_ratio=0.82)).run(
        output=out / "epsilon0.6_rh_ratio0.82.h5")
    result = invoke("sweep", grid_file, "--out", out, "--no-run", "--plot", "vx_rms:epsilon")
    assert result.exit_code == 0, result.output
    assert local.submitted == []
    rows = list(csv.DictReader(open(out / "summary.csv")))
    assert [r["status"] for r in rows] == ["missing"] * 3 + ["finished"]
    assert rows[0]["vx_rms"] == "" and float(rows[3]["vx_rms"]) > 0
    assert (out / "vx_rms-vs-epsilon.png").exists()


@pytest.mark.parametrize("args, fragment", [
    (["--plot", "vx_rms"], "--plot takes QTY:PARAM"),
    (["--plot", "vx_rms:"], "--plot takes QTY:PARAM"),
    (["--plot", "speed:epsilon"], "'speed' is not a quantity of ringbox analyze"),
    (["--plot", "vx_rms:seed"], "'seed' is not a swept parameter of"),
    (["--workers", "0"], "--workers must be at least 1"),
    (["--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], "not with --scheduler"),
    (["--t-min", "-1"], "--t-min must be a number of orbits >= 0"),
    (["--csv", "table.txt"], "end it in one of .csv"),
])
def test_bad_options_are_one_line_before_anything_is_written(tmp_path, grid_file, local,
                                                             monkeypatch, args, fragment):
    monkeypatch.chdir(tmp_path)
    result = invoke("sweep", grid_file, "--out", tmp_path / "d", *args)
    assert result.exit_code == 2, result.output
    assert result.stderr.startswith("ringbox: error: ") and fragment in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    assert local.submitted == [] and not list((tmp_path / "d").glob("*.h5"))


def test_a_bad_grid_file_is_one_line(tmp_path, local):
    path = tmp_path / "g.toml"
    for text, fragment in (("n = 60\n[grid]\nfoo = [1]\n", "'foo' of the grid file"),
                           ("n = 60\n", "has no runs"), ("n = [", "is not valid TOML")):
        path.write_text(text)
        result = invoke("sweep", path, "--out", tmp_path / "d")
        assert result.exit_code == 2 and fragment in result.stderr, result.stderr
    result = invoke("sweep", tmp_path / "none.toml")
    assert result.exit_code == 2 and "does not exist" in result.stderr
    assert not (tmp_path / "d").exists()


def test_a_file_of_another_configuration_stops_the_sweep(tmp_path, grid_file, local):
    out = tmp_path / "d"
    out.mkdir()
    Simulation(RingConfig(**BASE, epsilon=0.3, rh_ratio=0.7, seed=9)).run(
        output=out / "epsilon0.3_rh_ratio0.7.h5")
    result = invoke("sweep", grid_file, "--out", out)
    assert result.exit_code == 2 and "seed 9 != 1" in result.stderr
    assert local.submitted == []


def test_sweep_grid_in_python(tmp_path, local):
    rows = S.sweep_grid({**BASE, "grid": {"seed": [1, 2]}}, tmp_path / "d", progress=False)
    assert [r["run"] for r in rows] == ["seed1", "seed2"]
    assert all(r["status"] == "finished" and r["vx_rms"] > 0 for r in rows)
    assert rows[0]["vx_rms"] != rows[1]["vx_rms"]
    assert (tmp_path / "d" / "summary.csv").read_text().startswith("run,status,seed,n,")


def test_a_failed_run_leaves_the_table_of_the_others_then_says_so(tmp_path, grid_file, local,
                                                                   monkeypatch):
    real = S.run_task

    def failing(path, inputs):
        if "0.6" in path:
            raise RuntimeError("no luck")
        return real(path, inputs)

    monkeypatch.setattr(S, "run_task", failing)
    out = tmp_path / "d"
    result = invoke("sweep", grid_file, "--out", out)
    assert result.exit_code == 1 and "2 run(s) failed" in result.stderr
    rows = list(csv.DictReader(open(out / "summary.csv")))
    assert [r["status"] for r in rows] == ["finished", "finished", "missing", "missing"]


def test_sweep_on_a_real_local_cluster(tmp_path):
    """The whole command once through dask (one worker process): its files are finished."""
    path = tmp_path / "g.toml"
    path.write_text(GRID_TOML.replace("rh_ratio = [0.7, 0.82]", "seed = [1]"))
    result = invoke("sweep", path, "--out", tmp_path / "d", "--workers", "1")
    assert result.exit_code == 0, result.output
    assert "made: epsilon0.3_seed1, epsilon0.6_seed1; resumed: none" in result.stderr
    rows = list(csv.DictReader(open(tmp_path / "d" / "summary.csv")))
    assert [r["status"] for r in rows] == ["finished", "finished"]


# --- draw_sweep -----------------------------------------------------------------------------


def _lines(fig):
    """(label, x, y) of each errorbar series (a container's data line; the caps are lines too)."""
    return [(c.get_label(), list(c.lines[0].get_xdata()), list(c.lines[0].get_ydata()))
            for c in fig.axes[0].containers]


def test_draw_sweep_draws_one_line_per_value_of_the_other_parameters():
    rows = [{"tau": t, "epsilon": e, "vx_rms": 10 * t + e, "vx_rms_err": 0.1}
            for e in (0.25, 0.5) for t in (0.4, 0.2, 0.3)]
    rows.append({"tau": 0.5, "epsilon": 0.5, "vx_rms": None})  # an unfinished run
    fig = P.draw_sweep(rows, "vx_rms", "tau", others=["epsilon"], ylabel="vx_rms [r_h Omega]")
    lines = _lines(fig)
    assert [(label, x) for label, x, _ in lines] == [("epsilon = 0.25", [0.2, 0.3, 0.4]),
                                                     ("epsilon = 0.5", [0.2, 0.3, 0.4])]
    assert lines[1][2] == pytest.approx([2.5, 3.5, 4.5])
    assert fig.axes[0].get_ylabel() == "vx_rms [r_h Omega]"
    assert len(fig.axes[0].collections) == 2  # the error bars
    # against epsilon: three lines (one per tau), a categorical axis for a text parameter
    assert len(_lines(P.draw_sweep(rows, "vx_rms", "epsilon", others=["tau"]))) == 3
    text = [{"integrator": i, "vx_rms": v} for i, v in (("hermite", 4.3), ("sei", 4.5))]
    fig = P.draw_sweep(text, "vx_rms", "integrator")
    assert _lines(fig)[0][1:] == ([0, 1], [4.3, 4.5])
    assert [t.get_text() for t in fig.axes[0].get_xticklabels()] == ["hermite", "sei"]


def test_draw_sweep_says_why_it_cannot_draw():
    with pytest.raises(P.CannotPlot, match="no run has a value of lambda_ob"):
        P.draw_sweep([{"tau": 0.4, "lambda_ob": None}], "lambda_ob", "tau")
    with pytest.raises(P.CannotPlot, match="ellipse_sense is not a number"):
        P.draw_sweep([{"tau": 0.4, "ellipse_sense": "clockwise"}], "ellipse_sense", "tau")
