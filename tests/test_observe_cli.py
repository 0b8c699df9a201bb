"""``ringbox observe`` (paper/observe.py through the command line) and its two figures
(plots.draw_asymmetry, draw_occultation_profile, figure_observation,
figure_occultation_profile), on small synthetic run files written directly:

* ``random_run``: N = 400 spheres at independent uniform positions in a thin layer. Their
  shadows on z = 0 are independent too, each of area pi r^2 / sin B, so T = exp(-tau / sin B)
  along every direction and tau_obs = -sin B ln T is the dynamical optical depth at every B and
  phi (up to the finite N and the rays' sampling): no asymmetry.
* ``wake_run``: the same particles gathered into bands along phi = atan2(2, -1) = 116.57 deg
  (trailing wakes of pitch 26.57 deg), continued across the boundaries at snapshot times when
  the shearing offset is a whole ly. Seen along the bands, more light gets through:
  tau_obs is least at phi_min = 116.57.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from click.testing import CliRunner

from ringbox import cli as cli_module
from ringbox import open_run, plots
from ringbox.cli import cli
from ringbox.core.runfile import RunWriter

N, LX, LY, RH_RATIO = 400, 40.0, 40.0, 0.82
R_P = 1 / (2 * RH_RATIO)
TAU = N * math.pi * R_P**2 / (LX * LY)  # 0.292
WAKE_PHI = math.degrees(math.atan2(2.0, -1.0))  # 116.57: the bands run along (-1, 2)
RAYS = "2000"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def write_run(path, *, wakes=False, times=(0.0, 2.0 / 3.0), seed=0):
    """A run file of snapshots at ``times`` (1/Omega); no timeseries, so observe takes every
    snapshot. The bands of ``wakes`` are u = 2x + y in [0, 3) mod 10: 2 lx and ly are
    multiples of 10, so they are periodic in the box, and at t = k 2/3 the shearing offset
    1.5 lx t is k ly."""
    cfg = {"n": N, "lx": LX, "ly": LY, "epsilon": 0.5, "rh_ratio": RH_RATIO, "seed": 1,
           "tau": TAU, "orbits": 1.0}
    rng = np.random.default_rng(seed)
    w = RunWriter.create(path, cfg)
    for t in times:
        x = rng.uniform(-LX / 2, LX / 2, N)
        if wakes:
            u = rng.uniform(0.0, 3.0, N) + 10.0 * rng.integers(0, 100, N)
            y = (u - 2 * x + LY / 2) % LY - LY / 2
        else:
            y = rng.uniform(-LY / 2, LY / 2, N)
        pos = np.column_stack([x, y, rng.normal(0.0, 0.5, N)])
        vel = np.column_stack([np.zeros(N), -1.5 * x, np.zeros(N)])
        w.add_snapshot(t, pos, vel, np.arange(N))
    w.commit()
    w.close()
    return path


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


def observe_json(*args):
    result = invoke("observe", *args, "--json")
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout)


@pytest.fixture(scope="module")
def random_run(tmp_path_factory):
    # t = 0.5: a shearing offset that is not a whole ly, so the images are sheared
    return write_run(tmp_path_factory.mktemp("observe") / "random.h5", times=(0.0, 0.5))


@pytest.fixture(scope="module")
def wake_run(tmp_path_factory):
    return write_run(tmp_path_factory.mktemp("observe") / "wakes.h5", wakes=True)


@pytest.fixture(scope="module")
def random_obs(random_run):
    return observe_json(random_run, "--rays", RAYS)


@pytest.fixture(scope="module")
def wake_obs(wake_run):
    return observe_json(wake_run, "--rays", RAYS)


def _assert_one_error_line(result, *fragments):
    assert result.exit_code == 2, result.output
    err = result.stderr
    assert err.startswith("ringbox: error: "), err
    assert err.count("\n") == 1 and err.strip().endswith("."), err
    assert "Traceback" not in result.output
    assert result.stdout == ""
    for fragment in fragments:
        assert fragment in err, err


# --- help and defaults ----------------------------------------------------------------------


def test_help_names_the_options_and_the_defaults_agree_with_the_modules():
    from ringbox.analysis import occultation as oc
    from ringbox.paper import observe

    result = invoke("observe", "--help")
    assert result.exit_code == 0
    assert result.output.startswith("Usage: ringbox observe")
    text = " ".join(result.output.split())
    for option in ("--elevation", "--azimuth-step", "--rays", "--t-min", "--snapshots",
                   "--json", "--plot"):
        assert option in text
    assert "FIG_profile.png" in text
    # the defaults --help states without importing the modules (numba, scipy)
    assert cli_module.OBSERVE_DEFAULT_RAYS == oc.DEFAULT_RAYS
    assert cli_module.OBSERVE_MAX_SNAPSHOTS == observe.MAX_SNAPSHOTS
    stated = tuple(float(b) for b in cli_module.OBSERVE_DEFAULT_ELEVATIONS.split(","))
    assert stated == observe.DEFAULT_ELEVATIONS
    assert f"{oc.DEFAULT_RAYS:,}" in text
    assert "observe" in invoke("--help").output


# --- the numbers ------------------------------------------------------------------------------


def test_json_is_one_object_with_the_fan_the_options_asked_for(random_obs):
    from ringbox.paper.observe import DEFAULT_ELEVATIONS

    d = random_obs
    assert d["elevations"] == list(DEFAULT_ELEVATIONS)
    assert d["azimuths"] == [float(a) for a in range(0, 360, 10)]
    assert d["n_rays"] == int(RAYS) and d["n"] == N
    assert len(d["snapshot_times"]) == 2
    T = np.array(d["fan"]["T"], dtype=float)
    assert T.shape == (len(d["elevations"]), len(d["azimuths"]))
    assert len(d["fan"]["T"]) == len(d["elevations"])
    assert np.all((T >= 0) & (T <= 1))
    cov = np.array(d["fan"]["covered_fraction"], dtype=float)
    assert np.allclose(cov, 1 - T)
    assert [row["elevation"] for row in d["asymmetry"]] == d["elevations"]


def test_a_random_layer_shows_its_dynamical_optical_depth_from_every_direction(random_obs):
    d = random_obs
    assert d["tau_dynamic"] == pytest.approx(TAU, rel=1e-12)
    assert 0 < d["tau_normal"] < 2 * d["tau_dynamic"]
    assert d["tau_normal"] == pytest.approx(TAU, abs=0.04)
    assert 0 < d["tau_normal_err"] < 0.03
    B = np.array(d["elevations"])
    T = np.array(d["fan"]["T"], dtype=float)
    tau_obs = np.array(d["fan"]["tau_obs"], dtype=float)
    # tau_obs = -sin B ln T, row by row (the row of B, not another)
    assert np.allclose(tau_obs, -np.sin(np.radians(B))[:, None] * np.log(T))
    # the same optical depth at every B from 10 to 60 degrees and every azimuth (3.45 lets
    # only ~10 of the 2000 rays through: too few); T itself falls as exp(-tau / sin B)
    moderate = (B >= 10) & (B < 90)
    assert np.all(np.abs(tau_obs[moderate] - TAU) < 0.05), tau_obs[moderate]
    assert np.allclose(T[moderate].mean(axis=1), np.exp(-TAU / np.sin(np.radians(B[moderate]))),
                       rtol=0.15)
    for row in d["asymmetry"]:
        if 10 <= row["elevation"] < 90:
            assert row["amplitude"] < 0.15, row
            assert row["tau_min"] <= row["tau_mean"] <= row["tau_max"], row


def test_wakes_make_the_least_optical_depth_along_them(wake_obs, random_obs):
    d = wake_obs
    by_b = {row["elevation"]: row for row in d["asymmetry"]}
    for b in (10.0, 20.0, 30.0):
        row = by_b[b]
        assert abs(row["phi_min"] - WAKE_PHI) < 5.0, row
        # an asymmetry well above the random layer's at the same elevation
        random_row = next(r for r in random_obs["asymmetry"] if r["elevation"] == b)
        assert row["amplitude"] > 2.5 * random_row["amplitude"], (row, random_row)
    # and tau_obs at phi = phi_min (the nearest azimuth) is the row's least
    k = d["elevations"].index(10.0)
    tau = np.array(d["fan"]["tau_obs"][k], dtype=float)
    assert abs((d["azimuths"][int(np.argmin(tau))] - WAKE_PHI + 90) % 180 - 90) <= 10.0
    model = d["wake_model"]
    assert abs(model["phi_wake"] - WAKE_PHI) < 5.0, model
    assert 0 < model["gap_fraction"] <= 1 and model["h_over_lambda"] > 0
    assert d["map_gap_fraction"] is not None and 0 < d["map_gap_fraction"] < 1
    assert d["map_tau_gap"] < d["map_tau_wake"]


def test_options_reach_the_observation(random_run):
    d = observe_json(random_run, "--rays", "500", "--elevation", "20", "--elevation", "90",
                     "--azimuth-step", "30", "--snapshots", "1")
    assert d["elevations"] == [20.0, 90.0]
    assert d["azimuths"] == [30.0 * k for k in range(12)]
    assert d["n_rays"] == 500
    assert len(d["snapshot_times"]) == 1
    assert np.array(d["fan"]["T"]).shape == (2, 12)
    assert d["wake_model"] is None  # two elevations do not constrain it
    # --t-min after the first snapshot (t = 0) leaves the second (0.5 / 2 pi orbits)
    d = observe_json(random_run, "--rays", "500", "--elevation", "30", "--t-min", "0.05")
    assert d["snapshot_times"] == [pytest.approx(0.5 / (2 * math.pi))]


# --- the table --------------------------------------------------------------------------------


def _row(lines, b):
    return [line for line in lines if line.split("│")[0].strip() == b]


def test_the_table_has_a_row_per_elevation_below_90_and_the_json_numbers(random_run,
                                                                      random_obs):
    result = invoke("observe", random_run, "--rays", RAYS)
    assert result.exit_code == 0, result.output
    out = result.stdout
    assert "{" not in out
    lines = out.splitlines()
    assert lines[0].startswith(f"ringbox observe {random_run}")
    for row in random_obs["asymmetry"]:
        b = f"{row['elevation']:g}"
        found = _row(lines, b)
        if row["elevation"] >= 90:
            assert not found  # the face-on view is the tau_normal line
            continue
        assert len(found) == 1, (b, out)
        cells = [c.strip() for c in found[0].split("│")]
        assert cells[1].startswith(f"{row['tau_min']:.4g}")
        assert cells[3].startswith(f"{row['tau_mean']:.4g}")
        assert cells[5].startswith(f"{row['phi_min']:.3g}") and "±" in cells[5]
    by_name = {line.split("│")[0].strip(): line for line in lines if "│" in line}
    assert f"{random_obs['tau_dynamic']:.4g}" in by_name["tau_dynamic"]
    assert f"{random_obs['tau_normal']:.4g} ±" in by_name["tau_normal"]
    for key in ("pitch_angle", "phi_wake_from_pitch", "map_tau_gap", "map_tau_wake",
                "map_gap_fraction", "model_gap_fraction", "model_h_over_lambda",
                "model_tau_gap", "model_phi_wake"):
        assert key in by_name, key
    model = random_obs["wake_model"]
    assert f"{model['phi_wake']:.3g}" in by_name["model_phi_wake"]


def test_opaque_azimuths_and_elevations_are_said_so(random_run):
    """At B = 2 degrees the layer's shadows are 29 times as long: a few of the 2000 rays get
    through at some azimuths, none at others (tau_max None, 'opaque' in the table); at B = 1
    none gets through anywhere (a note instead of the asymmetry)."""
    args = ["--rays", RAYS, "--elevation", "2", "--elevation", "1", "--azimuth-step", "20",
            "--snapshots", "1"]
    d = observe_json(random_run, *args)
    T = np.array(d["fan"]["T"], dtype=float)
    assert np.any(T[0] == 0) and np.any(T[0] > 0)  # the case this test is about
    assert np.all(T[1] == 0)
    low, lowest = d["asymmetry"]
    assert low["tau_max"] is None and low["amplitude"] == 1.0
    assert low["tau_min"] == pytest.approx(-math.sin(math.radians(2.0)) * math.log(T[0].max()))
    assert "note" in lowest and "tau_min" not in lowest
    lines = invoke("observe", random_run, *args).stdout.splitlines()
    cells = [c.strip() for c in _row(lines, "2")[0].split("│")]
    assert cells[1] == f"{low['tau_min']:.4g}" and cells[2] == "opaque"
    cells = [c.strip() for c in _row(lines, "1")[0].split("│")]
    assert cells[1:4] == ["opaque"] * 3
    assert f"B = 1: {lowest['note']}." in lines


# --- the figures ------------------------------------------------------------------------------


def _is_png(path):
    return path.exists() and path.stat().st_size > 1000 and \
        path.read_bytes()[:8] == PNG_SIGNATURE


def test_plot_writes_the_polar_and_the_profile_figures(wake_run, tmp_path):
    fig = tmp_path / "obs.png"
    result = invoke("observe", wake_run, "--rays", "500", "--elevation", "10",
                    "--elevation", "30", "--snapshots", "1", "--plot", fig)
    assert result.exit_code == 0, result.output
    profile = tmp_path / "obs_profile.png"
    assert _is_png(fig) and _is_png(profile)
    assert f"picture: {fig}" in result.stdout and f"picture: {profile}" in result.stdout
    # with --json, stdout holds the object alone; the pictures are named on stderr
    fig.unlink()
    profile.unlink()
    result = invoke("observe", wake_run, "--rays", "500", "--elevation", "10", "--snapshots",
                    "1", "--plot", fig, "--json")
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout)["elevations"] == [10.0]
    assert f"picture: {profile}" in result.stderr
    assert _is_png(fig) and _is_png(profile)


def _labelled(ax, prefix):
    return [line for line in ax.lines if line.get_label().startswith(prefix)]


def test_draw_asymmetry_draws_a_closed_curve_per_elevation_below_90():
    az = np.arange(0.0, 180.0, 20.0)
    ok = 0.3 + 0.1 * np.cos(np.radians(2 * (az - 60)))
    with_opaque = [None, math.inf, *(0.5 + 0 * az[2:])]
    fig = plots.draw_asymmetry(az, [ok, with_opaque, 0.2 + 0 * az], [10.0, 3.45, 90.0],
                               tau_err=[0.01 + 0 * az] * 3, phi_wake=116.6, phi_model=120.0)
    ax = fig.axes[0]
    curves = _labelled(ax, "B = ")
    assert [c.get_label() for c in curves] == ["B = 10°", "B = 3.45°"]
    theta, r = (np.asarray(v, dtype=float) for v in curves[0].get_data())
    # phi and phi + 180, closed at 360
    assert np.allclose(np.degrees(theta), [*az, *(az + 180), 360.0])
    assert np.allclose(r, [*ok, *ok, ok[0]])
    # infinite and missing tau_obs are drawn at the rim (finite), marked as opaque
    r_max = ax.get_ylim()[1]
    _, r_opaque = curves[1].get_data()
    assert np.all(np.isfinite(r_opaque)) and np.isclose(max(r_opaque), r_max)
    assert r_max == pytest.approx(1.1 * (0.5 + 0.01))
    assert len(_labelled(ax, "opaque")) == 1
    axis = _labelled(ax, "wake axis (pitch)")
    assert len(axis) == 1
    theta, r = (np.asarray(v, dtype=float) for v in axis[0].get_data())
    assert np.allclose(np.degrees(theta[[0, 3]]), [116.6, 296.6])
    assert np.allclose(r[[0, 1]], [0.0, r_max])
    assert len(_labelled(ax, "wake axis (model fit)")) == 1
    # without the axes, only the curves
    fig = plots.draw_asymmetry(az, [ok], [30.0])
    assert len(fig.axes[0].lines) == 1


def test_draw_occultation_profile_shows_T_and_tau_obs():
    x = np.arange(-9.5, 10.0, 1.0)
    T = np.linspace(0.0, 1.0, len(x))
    face = np.full(len(x), 0.7)
    fig = plots.draw_occultation_profile(x, T, 10.0, 0.0, T_err=0.01 + 0 * x, T_face=face)
    ax_t, ax_tau = fig.axes
    assert len(_labelled(ax_t, "B = 10°")) == 1 and len(_labelled(ax_t, "face-on")) == 1
    assert np.allclose(_labelled(ax_t, "B = 10°")[0].get_ydata(), T)
    tau = np.asarray(_labelled(ax_tau, "B = 10°")[0].get_ydata(), dtype=float)
    with np.errstate(divide="ignore"):
        expect = -math.sin(math.radians(10.0)) * np.log(T)
    assert np.isnan(tau[0]) and np.allclose(tau[1:], expect[1:])
    assert np.allclose(_labelled(ax_tau, "face-on")[0].get_ydata(), -np.log(0.7))
    assert len(_labelled(ax_tau, "opaque")) == 1  # the T = 0 bin
    assert "x" in ax_tau.get_xlabel() and "r_h" in ax_tau.get_xlabel()


def test_figure_functions_on_a_run(wake_run, wake_obs):
    run = open_run(wake_run)
    fig = plots.figure_observation(run, wake_obs)
    below_90 = [b for b in wake_obs["elevations"] if b < 90]
    assert len(_labelled(fig.axes[0], "B = ")) == len(below_90)
    model = _labelled(fig.axes[0], "wake axis (model fit)")
    assert len(model) == 1 and f"{wake_obs['wake_model']['phi_wake']:.0f}°" in \
        model[0].get_label()
    fig = plots.figure_occultation_profile(run)
    ax_t, ax_tau = fig.axes
    view = f"B = {plots.PROFILE_ELEVATION:g}°, φ = {plots.PROFILE_AZIMUTH:g}°"
    x, T = (np.asarray(v, dtype=float) for v in _labelled(ax_t, view)[0].get_data())
    assert len(x) == int(LX / plots.PROFILE_RESOLUTION)
    assert x[0] == pytest.approx(-LX / 2 + 0.5) and x[-1] == pytest.approx(LX / 2 - 0.5)
    assert np.all((T >= 0) & (T <= 1))
    # a look across the bands at a low B sees more of them than the face-on one
    _, face = _labelled(ax_t, "face-on")[0].get_data()
    assert np.mean(T) < np.mean(face)
    with pytest.raises(plots.PlotOptionError):
        plots.figure_occultation_profile(run, index=5)
    with pytest.raises(ValueError, match="elevation"):
        plots.figure_occultation_profile(run, elevation=0.0)


def test_the_observe_figures_are_not_plot_kinds():
    assert "observation" not in plots.FIGURES and "occultation_profile" not in plots.FIGURES


# --- errors -----------------------------------------------------------------------------------


@pytest.mark.parametrize(("args", "fragments"), [
    (["--elevation", "0"], ["--elevation", "(0, 90]", "got 0"]),
    (["--elevation", "95"], ["--elevation", "got 95"]),
    (["--elevation", "30", "--elevation", "-3"], ["got -3"]),
    (["--elevation", "nan"], ["--elevation"]),
    (["--rays", "0"], ["--rays", "at least 1", "got 0"]),
    (["--azimuth-step", "50"], ["--azimuth-step", "divide 180"]),
    (["--azimuth-step", "90"], ["--azimuth-step", "at least 3"]),
    (["--azimuth-step", "0"], ["--azimuth-step"]),
    (["--snapshots", "0"], ["--snapshots", "at least 1"]),
    (["--t-min", "99"], ["--t-min 99", "after the run's end"]),
])
def test_bad_options_are_one_line_and_exit_2(random_run, args, fragments):
    _assert_one_error_line(invoke("observe", random_run, "--rays", "100", *args), *fragments)


def test_bad_files_are_one_line_and_exit_2(tmp_path, random_run):
    _assert_one_error_line(invoke("observe", tmp_path / "missing.h5"), "does not exist")
    empty = tmp_path / "empty.h5"
    w = RunWriter.create(empty, {"n": N, "lx": LX, "ly": LY, "epsilon": 0.5,
                                 "rh_ratio": RH_RATIO, "tau": TAU})
    w.close()
    _assert_one_error_line(invoke("observe", empty), "no snapshots")
    bad = tmp_path / "fig.h5"
    _assert_one_error_line(invoke("observe", random_run, "--plot", bad), "--plot", ".png")
    assert not bad.exists()
    # the profile's place is checked before any work too
    (tmp_path / "fig_profile.png").mkdir()
    _assert_one_error_line(invoke("observe", random_run, "--plot", tmp_path / "fig.png"))
    assert not (tmp_path / "fig.png").exists()
