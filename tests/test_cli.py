"""The ringbox command: runs, errors (status 2, one line, nothing written), resume, plot, help."""

from __future__ import annotations

import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from ringbox import RingConfig, __version__, open_run
from ringbox.cli import DEFAULT_RUN, _run_inputs, cli
from ringbox.core.config import ConfigError

TWO_PI = 2.0 * math.pi
# Valid and quick: r_p = 0.61 r_h, a 25 x 25 box is 20 diameters wide; about 40 steps.
TINY = ["--n", "60", "--lx", "25", "--ly", "25", "--orbits", "0.05", "--rh-ratio", "0.82",
        "--sample-every", "0.016"]
README = Path(__file__).resolve().parents[1] / "README.md"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


def _is_png(path):
    return path.exists() and path.read_bytes()[:8] == PNG_SIGNATURE


def _assert_one_error_line(result, *fragments):
    assert result.exit_code == 2, result.output
    err = result.stderr
    assert err.startswith("ringbox: error: "), err
    assert err.count("\n") == 1 and err.strip().endswith("."), err
    for fragment in fragments:
        assert fragment in err, err


@pytest.fixture
def in_tmp(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    return tmp_path


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    path = tmp_path_factory.mktemp("tiny") / "tiny.h5"
    result = invoke("run", *TINY, "--output", path)
    assert result.exit_code == 0, result.output
    return path, result


# --- help and version -----------------------------------------------------------------------


@pytest.mark.parametrize("command", [[], ["run"], ["resume"], ["plot"], ["analyze"], ["bench"]])
def test_help_on_every_command(command):
    for flag in ("--help", "-h"):
        result = invoke(*command, flag)
        assert result.exit_code == 0
        assert result.output.startswith(f"Usage: ringbox {' '.join(command)}".rstrip())


def test_run_help_describes_the_default_run():
    text = " ".join(invoke("run", "--help").output.split())
    assert "DEFAULT run" in text and "Table 3" in text
    assert f"n = {DEFAULT_RUN['n']}" in text and f"rh_ratio = {DEFAULT_RUN['rh_ratio']}" in text
    assert "RingConfig's defaults" in text


def test_version():
    result = invoke("--version")
    assert result.exit_code == 0 and __version__ in result.output


def test_python_m_ringbox():
    r = subprocess.run([sys.executable, "-m", "ringbox", "--help"], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0 and "resume" in r.stdout and "plot" in r.stdout
    r = subprocess.run([sys.executable, "-m", "ringbox", "run", "--epsilon", "3"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert r.stderr == "ringbox: error: epsilon must be in [0, 1], got 3.0.\n"


# --- run ------------------------------------------------------------------------------------


def test_run_writes_the_file_and_the_picture_and_names_both(tiny_run):
    path, result = tiny_run
    png = path.with_suffix(".png")
    assert f"run file: {path}" in result.stdout
    assert f"picture:  {png}" in result.stdout
    assert _is_png(png)
    run = open_run(path)
    assert run.config["n"] == 60 and run.config["orbits"] == 0.05
    assert run.snapshot_times[-1] == pytest.approx(0.05 * TWO_PI)
    summary = result.stdout.strip().splitlines()[-1]
    assert re.search(r"N = 60, tau = 0\.1121.*wall time [\d.]+ s, mean vx_rms of the second "
                     r"half = [\d.]+", summary), summary


def test_no_arguments_is_the_default_run():
    assert _run_inputs(None, {}) == DEFAULT_RUN
    cfg = RingConfig(**DEFAULT_RUN)  # Daisaka & Ida (1999) Table 3, first row
    assert (cfg.n, cfg.lx, cfg.ly, cfg.epsilon, cfg.rh_ratio) == (2460, 60, 60, 0.4, 0.675)
    assert cfg.tau == pytest.approx(1.2, abs=0.03) and cfg.orbits == DEFAULT_RUN["orbits"]
    # flags that are not physics keep the default run; physics flags or a file replace it
    assert _run_inputs(None, {"orbits": 2.0, "seed": 3}) == {**DEFAULT_RUN, "orbits": 2.0,
                                                            "seed": 3}
    for key, value in [("tau", 0.5), ("n", 100), ("lx", 30.0), ("ly", 30.0), ("epsilon", 0.1),
                       ("rh_ratio", 0.7)]:
        assert _run_inputs(None, {key: value, "orbits": None}) == {key: value}


def test_the_default_run_starts(in_tmp):
    result = invoke("run", "--orbits", "0.002", "--output", "default.h5")
    assert result.exit_code == 0, result.output
    assert "Table 3" in result.stdout
    cfg = open_run(in_tmp / "default.h5").config
    assert {k: cfg[k] for k in DEFAULT_RUN} == {**DEFAULT_RUN, "orbits": 0.002}


def test_config_file_and_flags_override_it(in_tmp):
    (in_tmp / "cfg.toml").write_text(
        'n = 60\nlx = 25.0\nly = 25.0\nrh_ratio = 0.82\nepsilon = 0.3\norbits = 0.03\n'
        'seed = 7\ncollisions = true\n')
    result = invoke("run", "cfg.toml", "--epsilon", "0.6", "--no-collisions", "-o", "c.h5")
    assert result.exit_code == 0, result.output
    cfg = open_run(in_tmp / "c.h5").config
    assert (cfg["n"], cfg["epsilon"], cfg["seed"], cfg["collisions"]) == (60, 0.6, 7, False)
    assert cfg["orbits"] == 0.03 and cfg["tau_requested"] is None and cfg["derived"] == "tau"


def test_without_output_a_timestamped_name_is_used_and_runs_do_not_collide(in_tmp):
    names = []
    for _ in range(2):
        result = invoke("run", *TINY)
        assert result.exit_code == 0, result.output
        names.append(re.search(r"run file: (\S+)", result.stdout).group(1))
    assert names[0] != names[1]
    for name in names:
        assert re.fullmatch(r"ringbox-\d{8}-\d{6}(-\d+)?\.h5", name), name
        assert (in_tmp / name).exists() and _is_png((in_tmp / name).with_suffix(".png"))
    assert len(list(in_tmp.glob("*.h5"))) == 2


# --- bad input: status 2, one sentence, nothing written -------------------------------------

BAD = {
    "epsilon above 1": (["--epsilon", "1.5"], ["epsilon must be in [0, 1]", "1.5"]),
    "epsilon below 0": (["--epsilon", "-0.1"], ["epsilon must be in [0, 1]", "-0.1"]),
    "lx zero": (["--lx", "0"], ["lx must be > 0"]),
    "ly negative": (["--ly", "-3"], ["ly must be > 0", "-3"]),
    "n zero": (["--n", "0"], ["n must be > 0"]),
    "n negative": (["--n", "-5"], ["n must be > 0", "-5"]),
    "orbits zero": (["--orbits", "0"], ["orbits must be > 0"]),
    "orbits negative": (["--orbits", "-1"], ["orbits must be > 0"]),
    "cadence zero": (["--sample-every", "0"], ["sample_every must be > 0"]),
    "seed negative": (["--seed", "-1"], ["seed must be >= 0"]),
    # tau 5 in the default 68.3 x 68.3 box and 20 r_p slab: phi = 5 (r_p / 20 r_p) 4/3 = 1/3
    "tau cannot be packed": (["--tau", "5"], ["filling factor 0.3333", "max_filling = 0.25"]),
    "over-determined": (["--n", "100", "--tau", "0.3", "--lx", "30", "--ly", "30"],
                        ["Over-determined", "n = 100", "tau = 0.3"]),
    "box too small": (["--n", "4", "--lx", "2", "--ly", "2"], ["at least 3 particle diameters"]),
    "gravity unknown": (["--gravity", "fmm"], ["--gravity", "fmm"]),
    "n not a number": (["--n", "abc"], ["--n", "abc", "ringbox run --help"]),
    "unknown option": (["--bogus"], ["--bogus"]),
    "missing config": (["nothere.toml"], ["nothere.toml", "does not exist"]),
}


@pytest.mark.parametrize("args, fragments", BAD.values(), ids=BAD.keys())
def test_bad_input_exits_2_with_one_sentence_and_writes_nothing(in_tmp, args, fragments):
    result = invoke("run", *args)
    _assert_one_error_line(result, *fragments)
    assert list(in_tmp.iterdir()) == []


@pytest.mark.parametrize("text, fragments", [
    ("tau = 0.3\nfoo = 1\n", ["Unknown key 'foo'", "cfg.toml"]),
    ("tau = 0.3\nfoo = 1\nbar = 2\n", ["'foo', 'bar'"]),
    ("[run]\ntau = 0.3\n", ["Unknown key 'run'"]),
    ("tau = \n", ["cfg.toml", "not valid TOML", "line 1"]),
    ("tau = 0.3\ntau = 0.4\n", ["not valid TOML"]),
    ('epsilon = "high"\n', ["epsilon must be a number"]),
    ("n = 60\nlx = 25.0\nly = 25.0\ntau = 0.1\n", ["Over-determined"]),
    ('integrator = "sei"\ndt_sei = 4.0\n', ["dt_sei must be in (0, pi)", "4.0"]),
], ids=["unknown key", "unknown keys", "a table", "malformed", "duplicate key", "bad type",
        "over-determined", "sei step too long"])
def test_bad_config_file_exits_2_and_writes_nothing(in_tmp, text, fragments):
    (in_tmp / "cfg.toml").write_text(text)
    _assert_one_error_line(invoke("run", "cfg.toml"), *fragments)
    assert [p.name for p in in_tmp.iterdir()] == ["cfg.toml"]


def test_flags_can_make_a_config_file_over_determined(in_tmp):
    (in_tmp / "cfg.toml").write_text("n = 60\nlx = 25.0\nly = 25.0\n")
    _assert_one_error_line(invoke("run", "cfg.toml", "--tau", "0.2"), "Over-determined")
    assert [p.name for p in in_tmp.iterdir()] == ["cfg.toml"]


def test_float32_gravity_flag_reaches_the_config_and_is_refused_with_hermite(in_tmp):
    _assert_one_error_line(invoke("run", "--n", 60, "--lx", 25.0, "--ly", 25.0,
                                  "--gravity-precision", "float32"),
                           "gravity_precision = float32", "integrator = hermite")
    assert list(in_tmp.iterdir()) == []
    out = in_tmp / "f32.h5"
    result = invoke("run", "--n", 60, "--lx", 25.0, "--ly", 25.0, "--orbits", 0.01,
                    "--integrator", "sei", "--gravity-precision", "float32", "--output", out)
    assert result.exit_code == 0
    assert open_run(out).config["gravity_precision"] == "float32"


def test_under_determined_is_a_config_error():
    # An explicit None ("derive this") is what makes a set under-determined, and neither TOML
    # (which has no null) nor the command line (a flag not given is simply left out) can say
    # None; so this case is only reachable from Python.
    for kwargs in ({"n": None, "tau": None}, {"lx": None}, {"tau": None, "lx": 30.0}):
        with pytest.raises(ConfigError, match="Under-determined"):
            RingConfig(**kwargs)


def test_existing_output_needs_force(in_tmp, tiny_run):
    src, _ = tiny_run
    out = in_tmp / "taken.h5"
    out.write_bytes(src.read_bytes())
    before = out.read_bytes()
    _assert_one_error_line(invoke("run", *TINY, "--output", out), "taken.h5", "--force")
    assert out.read_bytes() == before
    assert sorted(p.name for p in in_tmp.iterdir()) == ["taken.h5"]  # no picture either

    result = invoke("run", *TINY, "--seed", "5", "--output", out, "--force")
    assert result.exit_code == 0, result.output
    assert open_run(out).config["seed"] == 5 and _is_png(out.with_suffix(".png"))


def test_bad_output_paths(in_tmp):
    _assert_one_error_line(invoke("run", *TINY, "-o", "nodir/x.h5"), "does not exist")
    _assert_one_error_line(invoke("run", *TINY, "-o", "x.png"), ".png")
    (in_tmp / "d").mkdir()
    _assert_one_error_line(invoke("run", *TINY, "-o", "d"), "is a directory")
    assert [p.name for p in in_tmp.iterdir()] == ["d"]


# --- resume ---------------------------------------------------------------------------------


def test_resume_of_a_missing_file_exits_2(in_tmp):
    _assert_one_error_line(invoke("resume", "gone.h5"), "gone.h5", "does not exist")
    assert list(in_tmp.iterdir()) == []


def test_resume_of_a_file_that_is_not_a_run_exits_2(in_tmp):
    (in_tmp / "junk.h5").write_text("not hdf5")
    _assert_one_error_line(invoke("resume", "junk.h5"), "junk.h5", "Cannot read")
    assert [p.name for p in in_tmp.iterdir()] == ["junk.h5"]


def test_resume_of_a_finished_run_says_so(tiny_run):
    path, _ = tiny_run
    before = path.read_bytes()
    result = invoke("resume", path)
    assert result.exit_code == 0
    assert "already reached t = 0.05 orbits" in result.stdout
    assert path.read_bytes() == before


def test_resume_with_more_orbits_extends_the_run(in_tmp, tiny_run):
    src, _ = tiny_run
    path = in_tmp / "more.h5"
    path.write_bytes(src.read_bytes())
    result = invoke("resume", path, "--orbits", "0.08")
    assert result.exit_code == 0, result.output
    assert f"run file: {path}" in result.stdout and _is_png(path.with_suffix(".png"))
    run = open_run(path)
    assert run.config["orbits"] == 0.08
    assert run.snapshot_times[-1] == pytest.approx(0.08 * TWO_PI)
    assert np.all(np.diff(run.timeseries.t) > 0)
    _assert_one_error_line(invoke("resume", path, "--orbits", "nan"), "--orbits")


# --- plot and bench -------------------------------------------------------------------------


def test_plot_writes_pngs(in_tmp, tiny_run):
    src, _ = tiny_run
    path = in_tmp / "p.h5"
    path.write_bytes(src.read_bytes())
    result = invoke("plot", path)
    assert result.exit_code == 0, result.output
    written = [in_tmp / "p-snapshot-000001.png", in_tmp / "p-timeseries.png"]
    for png in written:
        assert f"picture: {png}" in result.stdout and _is_png(png)

    result = invoke("plot", path, "--kind", "snapshot", "--snapshot", "0", "-o", "first.png")
    assert result.exit_code == 0 and _is_png(in_tmp / "first.png")
    result = invoke("plot", path, "--kind", "timeseries", "-o", "ts.png")
    assert result.exit_code == 0 and _is_png(in_tmp / "ts.png")

    _assert_one_error_line(invoke("plot", path, "--snapshot", "7"), "--snapshot")
    _assert_one_error_line(invoke("plot", path, "-o", "one.png"), "--kind")
    _assert_one_error_line(invoke("plot", "gone.h5"), "does not exist")
    _assert_one_error_line(invoke("plot", path, "--kind", "pretty"), "--kind")


def test_bench_is_a_command():
    assert "bench" in invoke("--help").output
    assert "--quick" in invoke("bench", "--help").output


# --- the README's Python example ------------------------------------------------------------


@pytest.mark.skipif(not README.exists(), reason="README.md is not next to tests/")
def test_readme_python_example_runs(in_tmp):
    block = re.search(r"```python\n(.*?)```", README.read_text(), re.S).group(1)
    assert "from ringbox import RingConfig, Simulation, open_run" in block
    code = re.sub(r"orbits=\d+(\.\d*)?", "orbits=0.003", block)  # the same calls, but short
    namespace = {}
    exec(compile(code, "README.md", "exec"), namespace)
    assert (in_tmp / "run.h5").exists() and (in_tmp / "mine.h5").exists()
