"""A newcomer's first steps (issue 16): the default run by the fast validated method, the
paper's Hermite a flag away; run -> analyze -> plot -> the README's first Python example, as
commands in subprocesses (smaller and shorter than the default run, which takes tens of
seconds); and the figures' help and titles that they read first."""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from ringbox import RingConfig, open_run, plots
from ringbox.cli import DEFAULT_RUN, PHYSICS_KEYS, _run_inputs, cli
from ringbox.core.config import ConfigError


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


def ringbox(*args, cwd, timeout=300):
    """``python -m ringbox ARGS`` in ``cwd``, as a newcomer types it."""
    return subprocess.run([sys.executable, "-m", "ringbox", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout,
                          env={**os.environ, "COLUMNS": "120"})


def _no_physics(**flags):
    return {**dict.fromkeys(PHYSICS_KEYS), "orbits": None, **flags}


# --- the default run ------------------------------------------------------------------------


def test_the_default_run_is_table3_row1_by_sei_with_float32_direct_gravity():
    inputs = _run_inputs(None, _no_physics())
    assert inputs == DEFAULT_RUN
    cfg = RingConfig(**inputs)
    assert (cfg.n, cfg.lx, cfg.ly, cfg.epsilon, cfg.rh_ratio) == (2460, 60, 60, 0.4, 0.675)
    assert cfg.tau == pytest.approx(1.18, abs=0.01)
    assert (cfg.integrator, cfg.gravity, cfg.gravity_precision) == ("sei", "direct", "float32")
    assert cfg.dt_sei == pytest.approx(2 * math.pi / 1000)  # SEI's validated default step
    # wakes form within the first orbit; snapshots 1/8 orbit apart give the ellipse and tracks
    assert 1 < cfg.orbits <= 10 and cfg.snapshot_every <= 1 / 8


@pytest.mark.parametrize("flags, method", [
    ({"integrator": "hermite"}, ("hermite", "direct", "float64")),
    ({"gravity": "tree"}, ("sei", "tree", "float64")),
    ({"gravity_precision": "float64"}, ("sei", "direct", "float64")),
    ({"integrator": "sei", "gravity": "direct"}, ("sei", "direct", "float32")),
    ({"seed": 3, "orbits": 1.0}, ("sei", "direct", "float32")),
])
def test_method_flags_keep_the_rest_of_the_default_run(flags, method):
    cfg = RingConfig(**_run_inputs(None, _no_physics(**flags)))
    assert (cfg.integrator, cfg.gravity, cfg.gravity_precision) == method
    assert (cfg.n, cfg.lx, cfg.epsilon, cfg.rh_ratio) == (2460, 60, 0.4, 0.675)
    assert cfg.orbits == flags.get("orbits", DEFAULT_RUN["orbits"])


def test_hermite_with_float32_asked_for_is_refused_and_physics_flags_leave_the_default_run():
    with pytest.raises(ConfigError, match="float32 is implemented for gravity = direct with "
                                          "integrator = sei or gravity = tree with "
                                          "integrator = sei or gravity = gpu with "
                                          "integrator = sei or .* only"):
        RingConfig(**_run_inputs(None, _no_physics(integrator="hermite",
                                                   gravity_precision="float32")))
    assert _run_inputs(None, _no_physics(tau=0.5)) == {"tau": 0.5}  # RingConfig's defaults


def test_the_default_run_by_hermite_is_one_flag_away(tmp_path):
    result = invoke("run", "--integrator", "hermite", "--orbits", "0.001", "-o",
                    tmp_path / "h.h5")
    assert result.exit_code == 0, result.output
    assert "by hermite, direct gravity in float64" in result.stdout
    cfg = open_run(tmp_path / "h.h5").config
    assert (cfg["integrator"], cfg["gravity_precision"], cfg["n"]) == ("hermite", "float64", 2460)


def test_run_help_says_what_the_default_run_is_and_how_to_get_the_papers_method():
    text = " ".join(invoke("run", "--help").output.split())
    assert "fastest validated method (sei, direct gravity in float32)" in text
    assert f"{DEFAULT_RUN['orbits']:g} orbits" in text and "under a minute" in text
    assert "--integrator hermite: the paper's method" in text


# --- what the figures say -------------------------------------------------------------------


def test_plot_help_documents_every_kind():
    text = invoke("plot", "--help").output
    for kind in plots.FIGURES:
        assert re.search(rf"^\s+{kind}\s+\S", text, re.M), f"{kind} is not in plot --help"


@pytest.fixture(scope="module")
def synthetic_run(tmp_path_factory):
    from test_analyze import write_run

    return write_run(tmp_path_factory.mktemp("newcomer") / "syn.h5", orbits=6.0,
                     snapshot_times=6.0 - 0.1 * np.arange(20)[::-1], n=300)


def _texts(fig):
    out = [t.get_text() for t in fig.texts]  # the suptitle among them
    for ax in fig.axes:
        out += [ax.get_title(loc) for loc in ("left", "center", "right")]
    return out


def test_every_figure_of_a_run_says_n_once(synthetic_run):
    run = open_run(synthetic_run)
    for kind, figure in plots.FIGURES.items():
        try:
            fig = figure(run)
        except plots.CannotPlot:
            continue
        said = sum(t.count("N = ") for t in _texts(fig))
        assert said <= 1, (kind, _texts(fig))
    title = plots.figure_velocity(run).axes[0].get_title()
    assert title.count("N = 300") == 1 and "t = 6.00 orbits" in title
    # drawn from arrays without a title, the velocity figure still says N
    assert "N = 3" in plots.draw_velocity([1.0, -1.0, 0.5], [0.0, 1.0, 2.0]).axes[0].get_title()


# --- the path: run -> analyze -> plot -> Python ----------------------------------------------

# The default run's physics and method, smaller (the same tau) and shorter.
N_SMALL = 300
SIDE = DEFAULT_RUN["lx"] * math.sqrt(N_SMALL / DEFAULT_RUN["n"])
FLAGS = ["--n", N_SMALL, "--lx", f"{SIDE:.3f}", "--ly", f"{SIDE:.3f}",
         "--epsilon", DEFAULT_RUN["epsilon"], "--rh-ratio", DEFAULT_RUN["rh_ratio"],
         "--integrator", DEFAULT_RUN["integrator"],
         "--gravity-precision", DEFAULT_RUN["gravity_precision"],
         "--orbits", 0.5, "--snapshot-every", DEFAULT_RUN["snapshot_every"]]

# README's first Python example as the README has it, with shorter runs (the same calls), and
# a line that reports what it made
README = Path(__file__).resolve().parent.parent / "README.md"
README_BLOCK = re.search(r"```python\n(.*?)```", README.read_text(), re.S).group(1)
SHORTER = {"orbits=2,": "orbits=0.05,", "orbits=3,": "orbits=0.1,"}  # the run, then its sequel
README_EXAMPLE = re.sub("|".join(SHORTER), lambda m: SHORTER[m.group(0)], README_BLOCK) + """
import json
mine = open_run("mine.h5")
print(json.dumps({"n": cfg.n, "rows": series.n_rows, "vx_rms": float(series.vx_rms[-1]),
                  "t_last": last.t, "mine_times": list(mine.snapshot_times),
                  "mine_n": mine.snapshot(-1).pos.shape[0]}))
"""


def test_a_newcomers_path_run_analyze_plot_python(tmp_path):
    made = ringbox("run", *FLAGS, "--output", "first.h5", cwd=tmp_path)
    assert made.returncode == 0, made.stderr
    png = tmp_path / "first.png"
    assert f"run file: first.h5\npicture:  {png.name}" in made.stdout
    assert png.read_bytes()[:4] == b"\x89PNG"
    summary = made.stdout.strip().splitlines()[-1]
    assert re.match(rf"N = {N_SMALL}, tau = 1\.1\d*, t = 0\.5 orbits, wall time", summary)
    run = open_run(tmp_path / "first.h5")
    assert run.n_snapshots == 5 and run.config["integrator"] == "sei"

    table = ringbox("analyze", "first.h5", cwd=tmp_path)
    assert table.returncode == 0, table.stderr
    assert table.stdout.startswith("ringbox analyze first.h5")
    rows = {line.split("│")[0].strip(): line.split("│")[1].strip()
            for line in table.stdout.splitlines() if line.count("│") >= 3}
    assert int(rows["n"].replace(",", "")) == N_SMALL
    assert 0 < float(rows["vx_rms"]) < 20 and 0 < float(rows["Q"]) < 10
    from ringbox.paper.summary import summarize

    assert float(rows["vx_rms"]) == pytest.approx(summarize(tmp_path / "first.h5")["vx_rms"],
                                                  rel=1e-3)

    pictures = ringbox("plot", "first.h5", cwd=tmp_path)
    assert pictures.returncode == 0, pictures.stderr
    written = [line.removeprefix("picture: ") for line in pictures.stdout.splitlines()]
    skipped = re.findall(r"skipped the (\w+) figure", pictures.stderr)
    for kind in plots.FIGURES:
        name = "first-snapshot-000004.png" if kind == "snapshot" else f"first-{kind}.png"
        assert (str(tmp_path / name) in written or name in written) != (kind in skipped), kind
    assert len(written) >= len(plots.FIGURES) - 2  # a 0.5-orbit run lacks at most a spectrum
    for path in written:
        assert (tmp_path / path).read_bytes()[:4] == b"\x89PNG"

    (tmp_path / "example.py").write_text(textwrap.dedent(README_EXAMPLE))
    python = subprocess.run([sys.executable, "example.py"], cwd=tmp_path, capture_output=True,
                            text=True, timeout=300)
    assert python.returncode == 0, python.stderr
    d = json.loads(python.stdout.strip().splitlines()[-1])
    assert d["n"] == round(0.4 * 900 / (math.pi * (1 / (2 * 0.82)) ** 2))  # tau lx ly / pi r_p^2
    assert d["rows"] == 4 and 0 < d["vx_rms"] < 20
    assert d["t_last"] == pytest.approx(0.05 * 2 * math.pi)
    # the sequel: its start and then every 0.1 orbit, to its end at 0.1
    assert d["mine_times"] == pytest.approx([0.05 * 2 * math.pi, 0.1 * 2 * math.pi])
    assert d["mine_times"][-1] == pytest.approx(0.1 * 2 * math.pi) and d["mine_n"] == d["n"]
