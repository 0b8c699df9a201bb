"""Every ``ringbox plot --kind`` writes a non-blank figure from a small synthetic run file."""

from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner
from matplotlib.image import imread
from PIL import Image
from test_analyze import write_run

from ringbox.cli import PLOT_KINDS, cli

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


def _assert_png_with_content(path):
    assert path.read_bytes()[:8] == PNG_SIGNATURE, path
    image = imread(path)
    assert image.ndim == 3 and min(image.shape[:2]) > 100
    rgb = image[..., :3]
    assert rgb.var() > 1e-4  # not blank
    assert (rgb.min(axis=-1) < 0.5).mean() > 0.002  # some ink, not just a frame


def _assert_gif_with_frames(path, n_frames):
    assert path.read_bytes()[:6] == b"GIF89a", path
    with Image.open(path) as im:
        assert im.n_frames == n_frames and min(im.size) > 100
        im.seek(n_frames - 1)
        assert np.asarray(im.convert("L")).var() > 1.0


@pytest.fixture(scope="module")
def run_file(tmp_path_factory):
    # 20 snapshots 0.1 t_K apart and a 6-orbit timeseries: small, but every kind applies
    return write_run(tmp_path_factory.mktemp("kinds") / "syn.h5", orbits=6.0,
                     snapshot_times=6.0 - 0.1 * np.arange(20)[::-1], n=300)


@pytest.mark.parametrize("kind", [k for k in PLOT_KINDS if k != "movie"])
def test_each_kind_writes_a_png(tmp_path, run_file, kind):
    out = tmp_path / f"{kind}.png"
    result = invoke("plot", run_file, "--kind", kind, "-o", out)
    assert result.exit_code == 0, result.output
    assert result.stdout.strip() == f"picture: {out}"
    _assert_png_with_content(out)


def test_movie_writes_an_animated_gif(tmp_path, run_file):
    out = tmp_path / "movie.gif"
    result = invoke("plot", run_file, "--kind", "movie", "-o", out)
    assert result.exit_code == 0, result.output
    _assert_gif_with_frames(out, 20)


def test_all_writes_every_kind_with_default_names(tmp_path, run_file):
    path = tmp_path / "r.h5"
    path.write_bytes(run_file.read_bytes())
    result = invoke("plot", path, "--kind", "all")
    assert result.exit_code == 0, result.output
    names = [f"r-snapshot-{19:06d}.png"] + [f"r-{k}.png" for k in PLOT_KINDS
                                            if k not in ("snapshot", "movie")]
    for name in names:
        assert f"picture: {tmp_path / name}" in result.stdout
        _assert_png_with_content(tmp_path / name)
    assert not (tmp_path / "r-movie.gif").exists()  # the movie only with --movie


def test_tracks_of_chosen_ids(tmp_path, run_file):
    out = tmp_path / "t.png"
    assert invoke("plot", run_file, "--kind", "tracks", "--ids", "3, 7", "-o", out).exit_code == 0
    _assert_png_with_content(out)
    for ids, fragment in (("3,999", "999"), ("a,b", "--ids")):
        result = invoke("plot", run_file, "--kind", "tracks", "--ids", ids, "-o", out)
        assert result.exit_code == 2 and fragment in result.stderr


def test_a_kind_the_run_cannot_give(tmp_path):
    # 7 samples: too few for a spectrum. Asked for, that is an error; within all, a note.
    path = write_run(tmp_path / "short.h5", orbits=0.1, snapshot_times=[0.0, 0.1], n=100)
    result = invoke("plot", path, "--kind", "spectrum")
    assert result.exit_code == 2 and result.stderr.startswith("ringbox: error: No spectrum")
    result = invoke("plot", path, "--kind", "all")
    assert result.exit_code == 0, result.output
    assert "skipped the spectrum figure" in result.stderr
    assert "picture:" in result.stdout and not (tmp_path / "short-spectrum.png").exists()
    assert (tmp_path / "short-correlation.png").exists()


# --- the same figures from Python: ringbox.plots.FIGURES ---------------------------------------


def test_plot_kinds_are_the_figure_registry_and_the_movie():
    from ringbox import plots

    assert PLOT_KINDS == (*plots.FIGURES, "movie")


@pytest.mark.parametrize("kind", [k for k in PLOT_KINDS if k != "movie"])
def test_each_registered_kind_returns_a_figure(tmp_path, run_file, kind):
    from matplotlib.figure import Figure

    from ringbox import open_run, plots

    run = open_run(run_file)
    fig = plots.FIGURES[kind](run, index=-1, ids=None, t_min=None)
    assert isinstance(fig, Figure) and fig.axes
    assert isinstance(plots.FIGURES[kind](run), Figure)  # the options have defaults
    _assert_png_with_content(plots.save(fig, tmp_path / f"{kind}.png"))


def test_figure_functions_take_their_own_options(run_file):
    from matplotlib.figure import Figure

    from ringbox import open_run, plots

    run = open_run(run_file)
    assert isinstance(plots.figure_timeseries(run, t_min=2.0), Figure)
    assert isinstance(plots.figure_snapshot(run, 0), Figure)
    assert isinstance(plots.figure_tracks(run, ids=[3, 7]), Figure)


def test_figures_say_why_they_cannot_be_made(tmp_path, run_file):
    from ringbox import open_run, plots

    short = open_run(write_run(tmp_path / "short.h5", orbits=0.1, snapshot_times=[0.0, 0.1],
                               n=100))
    with pytest.raises(plots.CannotPlot, match="no spectrum"):
        plots.figure_spectrum(short)
    empty = open_run(write_run(tmp_path / "empty.h5", orbits=1.0, snapshot_times=[], n=50))
    for kind in ("snapshot", "velocity", "ks", "bulk", "regions", "correlation"):
        with pytest.raises(plots.CannotPlot, match="no snapshots"):
            plots.FIGURES[kind](empty)
    with pytest.raises(plots.CannotPlot, match="no snapshots"):
        plots.write_movie(empty, tmp_path / "m.gif")

    run = open_run(run_file)
    with pytest.raises(plots.PlotOptionError, match=r"\[-20, 19\]") as e:
        plots.figure_velocity(run, index=20)
    assert e.value.option == "index"
    with pytest.raises(plots.PlotOptionError, match="999") as e:
        plots.figure_tracks(run, ids=[3, 999])
    assert e.value.option == "ids"


def test_the_command_reads_the_registry_without_matplotlib():
    import subprocess
    import sys

    code = ("import sys, ringbox.cli; "
            "print(sorted(m for m in ('matplotlib', 'scipy', 'h5py') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
