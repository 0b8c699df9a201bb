"""A ring given in SI through the config file's [physical] table and ``--physical``, its scale
stored in the run file, and ``analyze`` / ``plot`` with ``--units si``."""

from __future__ import annotations

import json
import math

import pytest
from click.testing import CliRunner

from ringbox import RingConfig, open_run
from ringbox.cli import cli
from ringbox.core.config import ConfigError, expand_physical
from ringbox.core.units import G_SI, PhysicalScale

# REBOUND's Saturn's-rings sheet in a smaller box: 1-4 m particles of 400 kg/m^3, 400 kg/m^2
TABLE = """
orbits = 0.05
integrator = "sei"
sample_every = 0.005
snapshot_every = 0.025
[physical]
planet = "saturn"
a = 1.3e8
density = 400.0
r_min = 1.0
r_max = 4.0
sigma = 400.0
lx = 80.0
restitution = "bridges"
"""


def test_a_physical_table_becomes_hill_inputs_with_their_scale():
    cfg = RingConfig.from_toml(TABLE)
    sc = PhysicalScale.from_dict(cfg.scale)
    # r_h by hand: the mutual Hill radius of two 4 m particles, a (2 m / 3 M)^(1/3)
    m = 4 / 3 * math.pi * 400 * 4.0**3
    planet = 3.7931187e16 / G_SI
    r_h = 1.3e8 * (2 * m / (3 * planet)) ** (1 / 3)
    assert sc.r_h == pytest.approx(r_h, rel=1e-12)
    assert cfg.r_p * r_h == pytest.approx(4.0) and cfg.r_min * r_h == pytest.approx(1.0)
    assert cfg.lx * r_h == pytest.approx(80.0) and cfg.ly == cfg.lx
    assert cfg.size_distribution == "power" and cfg.size_ratio == 4.0
    assert sc.surface_density_si(cfg.sigma) == pytest.approx(400.0, rel=2 / cfg.n)
    # Bridges' 0.0077 cm/s in r_h Omega
    omega = math.sqrt(3.7931187e16 / 1.3e8**3)
    assert cfg.restitution_vc == pytest.approx(7.7e-5 / (r_h * omega), rel=1e-9)
    # the scale round-trips through the run file's JSON config
    again = RingConfig.from_dict(json.loads(json.dumps(cfg.to_dict())))
    assert again == cfg


def test_a_quantity_given_both_ways_is_an_error():
    with pytest.raises(ConfigError, match="both in the .physical. table"):
        expand_physical({"tau": 0.3, "physical": {"a": 1.3e8, "radius": 1.0, "tau": 0.4,
                                                  "lx": 100.0}})
    with pytest.raises(ConfigError, match="disagrees with the physical scale"):
        cfg = RingConfig.from_toml(TABLE)
        RingConfig(**{**cfg.inputs(), "rh_ratio": cfg.rh_ratio * 1.01})


def test_run_analyze_and_plot_in_si(tmp_path):
    runner = CliRunner()
    (tmp_path / "ring.toml").write_text(TABLE)
    out = tmp_path / "ring.h5"
    res = runner.invoke(cli, ["run", str(tmp_path / "ring.toml"), "-o", str(out)])
    assert res.exit_code == 0, res.output
    assert "in SI: r_h = " in res.output
    run = open_run(out)
    sc = PhysicalScale.from_dict(run.config["scale"])
    # stdout alone: a short run's warning goes to stderr beside the JSON
    hill = json.loads(runner.invoke(cli, ["analyze", str(out), "--json"]).stdout)
    res = runner.invoke(cli, ["analyze", str(out), "--json", "--units", "si"])
    assert res.exit_code == 0, res.output
    si = json.loads(res.stdout)
    assert si["units"]["vx_rms"] == "mm/s" and si["units"]["lx"] == "m"
    assert si["lx"] == pytest.approx(80.0)
    assert si["vx_rms"] == pytest.approx(hill["vx_rms"] * sc.r_h * sc.omega * 1e3)
    assert si["t_end"] == pytest.approx(hill["t_end"] * 2 * math.pi / sc.omega / 3600)
    assert si["sigma"] == pytest.approx(hill["sigma"] * sc.mass_unit / sc.r_h**2)
    assert si["r_max"] <= 4.0 + 1e-9 and si["r_min"] >= 1.0 - 1e-9
    assert si["Q"] == hill["Q"]  # dimensionless: untouched
    text = runner.invoke(cli, ["analyze", str(out), "--units", "si"]).output
    assert "mm/s" in text and "kg/m^2" in text
    for kind in ("snapshot", "timeseries"):
        png = tmp_path / f"{kind}.png"
        res = runner.invoke(cli, ["plot", str(out), "--kind", kind, "--units", "si", "-o",
                                  str(png)])
        assert res.exit_code == 0, res.output
        assert png.stat().st_size > 1000
    res = runner.invoke(cli, ["plot", str(out), "--kind", "all", "--units", "si"])
    assert res.exit_code == 0, res.output
    # the kinds drawn in Hill units get SI axes beside theirs, at the scale's factors
    from ringbox import plots

    fig = plots.FIGURES["velocity"](run, units="si")
    hill = fig.axes[0]
    secondary = hill.child_axes
    assert len(secondary) == 2  # vx below, vy + 1.5 x on the right
    sec = next(a for a in secondary if "mm" in a.get_xlabel())
    fig.draw_without_rendering()  # a secondary axis takes its limits when drawn
    lo, hi = hill.get_xlim()
    assert sec.get_xlim() == pytest.approx((lo * sc.velocity_unit * 1e3,
                                            hi * sc.velocity_unit * 1e3))


def test_si_needs_a_ring_given_in_si(tmp_path):
    runner = CliRunner()
    out = tmp_path / "hill.h5"
    assert runner.invoke(cli, ["run", "--n", "30", "--lx", "20", "--orbits", "0.01", "-o",
                               str(out)]).exit_code == 0
    for args in (["analyze", str(out), "--units", "si"],
                 ["plot", str(out), "--kind", "snapshot", "--units", "si"]):
        res = runner.invoke(cli, args)
        assert res.exit_code == 2 and "holds no physical scale" in res.output


@pytest.mark.parametrize("flags, words", [
    (["--physical", "a=1.3e8", "--physical", "r_min=2", "--physical", "r_max=1",
      "--physical", "tau=0.3", "--physical", "lx=100"], "r_min"),
    (["--physical", "a=1.3e8", "--physical", "radius=1", "--physical", "tau=0.3",
      "--physical", "sigma=300", "--physical", "lx=100"], "sigma"),
    (["--physical", "a"], "KEY=VALUE"),
    (["--physical", "a=1.3e8", "--physical", "radius=1", "--physical", "tau=0.3",
      "--physical", "lx=100", "--physical", "colour=red"], "colour"),
    (["--physical", "a=1.3e8", "--physical", "radius=1", "--physical", "tau=0.3",
      "--physical", "lx=100", "--tau", "0.2"], "both in the [physical] table"),
])
def test_physical_flags_errors_are_one_line(flags, words, tmp_path):
    res = CliRunner().invoke(cli, ["run", *flags, "-o", str(tmp_path / "x.h5")])
    assert res.exit_code == 2, res.output
    assert words in res.output and len(res.output.strip().splitlines()) == 1
    assert not (tmp_path / "x.h5").exists()


def test_physical_flags_run(tmp_path):
    out = tmp_path / "x.h5"
    res = CliRunner().invoke(cli, ["run", "--physical", "planet=saturn", "--physical",
                                   "a=1.3e8", "--physical", "radius=1.0", "--physical",
                                   "tau=0.3", "--physical", "lx_lambda_cr=1.0", "--orbits",
                                   "0.01", "-o", str(out)])
    assert res.exit_code == 0, res.output
    cfg = open_run(out).ring_config()
    assert cfg.size_distribution in ("equal", "power") and cfg.sizes.uniform
    # one lambda_cr in r_h, of the Sigma asked for (n is rounded: within 1/n)
    assert cfg.lx == pytest.approx(4 * math.pi**2 * cfg.sigma, rel=1 / cfg.n)
