"""Size distributions through every layer: the law drawn, the config's mixed-size definitions,
initial conditions without overlaps, the run loop (sized collisions, masses in gravity, the step
bound of the smallest pair), the run file and resume, the CLI."""

from __future__ import annotations

import math

import numpy as np
import pytest
from click.testing import CliRunner

from ringbox import RingConfig, Simulation, open_run
from ringbox.cli import cli
from ringbox.core.config import ConfigError
from ringbox.core.initial import initial_conditions
from ringbox.core.sizes import PowerLawSizes, masses_of
from ringbox.core.state import State

# a small sized ring: radii 4x apart, q = 3, in a 30 r_h box (N ~ 300)
SIZED = dict(tau=0.3, lx=30.0, ly=30.0, rh_ratio=0.82, size_distribution="power",
             size_ratio=4.0, size_index=3.0, seed=5)


def _kolmogorov_p(d: float, n: int) -> float:
    """The asymptotic probability of a KS distance >= d for n samples:
    2 sum_k (-1)^(k-1) exp(-2 k^2 n d^2) (with Stephens' small-n correction of the argument)."""
    x = (math.sqrt(n) + 0.12 + 0.11 / math.sqrt(n)) * d
    return float(min(1.0, max(0.0, 2 * sum((-1) ** (k - 1) * math.exp(-2 * k * k * x * x)
                                         for k in range(1, 101)))))


def _ks_distance(sample, cdf) -> float:
    s = np.sort(sample)
    f = cdf(s)
    n = len(s)
    return float(max(np.max(np.arange(1, n + 1) / n - f), np.max(f - np.arange(n) / n)))


def _law_cdf(q, s_min):
    """dN/ds ~ s^-q on [s_min, 1], integrated by hand."""
    def cdf(s):
        if q == 1.0:
            return np.log(s / s_min) / np.log(1 / s_min)
        return (s ** (1 - q) - s_min ** (1 - q)) / (1 - s_min ** (1 - q))
    return cdf


@pytest.mark.parametrize("q", [3.0, 2.5, 1.0, 0.0, 4.5])
def test_drawn_radii_follow_their_law(q):
    law = PowerLawSizes(ratio=10.0, q=q)
    rng = np.random.default_rng(7)
    s = law.fractions(4000, rng)
    assert np.all(np.diff(s) <= 0) and s.min() >= 0.1 and s.max() <= 1.0  # largest first
    cdf = _law_cdf(q, 0.1)
    # the stratified draw is a sample of the law: it passes a KS test (it is closer than plain
    # draws, so its distance is well below the 5% critical value)
    assert _kolmogorov_p(_ks_distance(s, cdf), len(s)) > 0.05
    # plain inverse-CDF draws from the same quantile function: a real KS test
    plain = law.quantile(np.random.default_rng(8).random(4000))
    assert _kolmogorov_p(_ks_distance(plain, cdf), len(plain)) > 0.01
    # and a wrong law fails it: the quantiles of q + 1 are not those of q
    wrong = PowerLawSizes(ratio=10.0, q=q + 1.0).quantile(np.random.default_rng(9).random(4000))
    assert _kolmogorov_p(_ks_distance(wrong, cdf), len(wrong)) < 1e-6


@pytest.mark.parametrize("q", [3.0, 1.0, 2.0])
def test_moments_are_the_integrals_of_the_law(q):
    law = PowerLawSizes(ratio=4.0, q=q)
    s = np.linspace(0.25, 1.0, 400_001)
    pdf = s**-q
    for k in (1, 2, 3):
        want = np.trapezoid(s**k * pdf, s) / np.trapezoid(pdf, s)
        assert law.moment(k) == pytest.approx(want, rel=1e-9)


def test_config_definitions_for_mixed_sizes():
    cfg = RingConfig(**SIZED)
    r_p = 1 / (2 * 0.82)
    assert cfg.r_p == pytest.approx(r_p) and cfg.r_min == pytest.approx(r_p / 4)
    # <s^2> and <s^3> of q = 3 on [1/4, 1], by hand: int s^(k-3) / int s^-3
    norm = (4**2 - 1) / 2
    m2, m3 = math.log(4) / norm, (1 - 0.25) / norm
    assert cfg.size_moment(2) == pytest.approx(m2) and cfg.size_moment(3) == pytest.approx(m3)
    assert cfg.n == round(0.3 * 900 / (math.pi * r_p**2 * m2))
    assert cfg.tau == pytest.approx(cfg.n * math.pi * r_p**2 * m2 / 900)
    assert cfg.sigma == pytest.approx(cfg.n * 1.5 * m3 / 900)
    slab = cfg.slab_thickness * r_p * 900
    assert cfg.filling_factor == pytest.approx(cfg.n * 4 / 3 * math.pi * r_p**3 * m3 / slab)
    # equal sizes: the moments are 1, and the paper's formulas come back exactly
    eq = RingConfig(tau=0.3, lx=30.0, ly=30.0, rh_ratio=0.82)
    assert eq.size_moment(2) == 1.0 and eq.size_moment(3) == 1.0
    assert eq.tau == pytest.approx(eq.n * math.pi * r_p**2 / 900, rel=1e-15)


@pytest.mark.parametrize("bad, key", [
    (dict(size_ratio=0.5), "size_ratio"),  # r_min > r_max
    (dict(size_ratio=1000.0), "size_ratio"),
    (dict(size_index=-1.0), "size_index"),
    (dict(size_index=11.0), "size_index"),
    (dict(size_index=math.nan), "size_index"),
    (dict(size_distribution="lognormal"), "size_distribution"),
    (dict(size_distribution="equal"), "size_ratio"),  # a ratio without the power law
    (dict(tau=3.0, slab_thickness=4.0), "filling"),  # a mixture that cannot be packed
])
def test_bad_size_inputs_are_one_sentence(bad, key):
    with pytest.raises(ConfigError) as e:
        RingConfig(**{**SIZED, **bad})
    text = str(e.value)
    assert key in text and text.count(". ") == 0 and text.endswith(".")


def _pairs_closer_than_contact(pos, radius, lx, ly):
    """Every pair (brute force, nearest image in x and y, unsheared at t = 0) that overlaps."""
    d = pos[:, None, :] - pos[None, :, :]
    d[..., 0] -= lx * np.rint(d[..., 0] / lx)
    d[..., 1] -= ly * np.rint(d[..., 1] / ly)
    r = np.sqrt(np.einsum("ijk,ijk->ij", d, d))
    contact = radius[:, None] + radius[None, :]
    i, j = np.nonzero(np.triu(r < contact, 1))
    return list(zip(i.tolist(), j.tolist(), strict=True))


def test_initial_conditions_of_a_mixture_have_no_overlap_and_the_configs_tau():
    cfg = RingConfig(**{**SIZED, "tau": 0.8, "slab_thickness": 12.0})
    pos, vel, radius, rng = initial_conditions(cfg)
    assert radius.shape == (cfg.n,) and np.all(np.diff(radius) <= 0)
    assert radius.max() <= cfg.r_p and radius.min() >= cfg.r_min
    assert _pairs_closer_than_contact(pos, radius, cfg.lx, cfg.ly) == []
    assert np.all(np.abs(pos[:, 2]) < 0.5 * cfg.slab_thickness * cfg.r_p)
    tau = math.pi * np.sum(radius**2) / cfg.area
    assert abs(tau - cfg.tau) < cfg.tau / cfg.n  # stratified: within 1/n of the expected
    again = initial_conditions(cfg)
    assert np.array_equal(again[0], pos) and np.array_equal(again[2], radius)
    # equal sizes draw no radii
    assert initial_conditions(RingConfig(n=50, lx=30.0))[2] is None


def test_a_sized_run_binds_masses_bounds_its_step_by_the_smallest_pair_and_conserves_momentum(
        monkeypatch):
    cfg = RingConfig(**SIZED, orbits=0.05, integrator="hermite")
    sim = Simulation(cfg)
    assert np.array_equal(sim.mass, masses_of(sim.radius, cfg.r_p))
    assert sim.mass.max() == pytest.approx(1.5, rel=0.05)
    assert np.array_equal(sim.gravity.masses, sim.mass)
    assert sim.integrator.min_contact == 2 * sim.radius.min()
    # with slow particles the collision bound is the one in force: eta 2 r_min / (2 max |u|)
    sim.state.vel[:, [0, 2]] *= 1e3
    sim.state.vel[:, 1] = -1.5 * sim.pos[:, 0] + 1e3 * (sim.vel[:, 1] + 1.5 * sim.pos[:, 0])
    from ringbox.core.box import peculiar

    u = peculiar(sim.pos, sim.vel)
    umax = np.sqrt(np.max(np.sum(u * u, axis=1)))
    assert sim.timestep() == pytest.approx(cfg.eta_coll * 2 * sim.radius.min() / (2 * umax))
    # the loop's collisions between unequal spheres keep the mass-weighted momentum (each
    # moves by its partner's share of the impulse); Hill's equations alone do not (tides), so
    # the collision part of each step is checked on its own
    import ringbox.core.simulation as simulation

    def momentum_checked(kernel, mass_at, seen):
        """kernel, asserting that each call keeps sum m v (the masses are its argument
        mass_at) and recording its impacts in seen."""

        def checked(*args):
            mass, vel = args[mass_at], args[1]
            before = mass @ vel
            out = kernel(*args)
            seen.append(out[0])
            assert np.allclose(mass @ vel, before, rtol=0, atol=1e-12 * np.abs(before).max())
            return out

        return checked

    import ringbox.core.contacts as contacts

    # one check a step searches anew; four go through the step's candidate list (contacts.py)
    for module, name, mass_at, checks in ((simulation, "resolve_collisions_sized", 6, 1),
                                          (contacts, "resolve_listed", 7, 4)):
        seen = []
        monkeypatch.setattr(module, name, momentum_checked(getattr(module, name), mass_at, seen))
        sim = Simulation(cfg.replace(gravity="none", integrator="sei", collision_checks=checks))
        for _ in range(60):
            sim.step(sim.timestep())
        assert len(seen) == 60 * checks and sum(seen) > 0


def test_the_run_file_holds_radii_and_masses_and_resume_continues_bit_for_bit(tmp_path):
    cfg = RingConfig(**SIZED, orbits=0.1, integrator="sei", checkpoint_every=0.05,
                     snapshot_every=0.05)
    whole = Simulation(cfg).run(output=tmp_path / "whole.h5")
    run = open_run(tmp_path / "whole.h5")
    assert run.particles is not None
    assert run.particles["radius"].shape == (cfg.n,)
    snap = run.snapshot(-1)
    assert np.array_equal(snap.radius, run.particles["radius"][snap.id])
    assert np.array_equal(snap.mass, masses_of(snap.radius, cfg.r_p))
    ts = whole.timeseries
    assert {"vx_rms_m", "vy_rms_m", "vz_rms_m"} <= set(ts)
    assert not np.array_equal(ts.vx_rms_m, ts.vx_rms)  # the weights matter
    # stop half-way, resume from the file: the same steps, the same bits
    half = Simulation(cfg)
    half.run(orbits=0.05, output=tmp_path / "half.h5")
    Simulation.resume(tmp_path / "half.h5").run(orbits=0.1)
    a, b = open_run(tmp_path / "whole.h5"), open_run(tmp_path / "half.h5")
    assert np.array_equal(a.snapshot(-1).pos, b.snapshot(-1).pos)
    assert np.array_equal(a.snapshot(-1).vel, b.snapshot(-1).vel)
    assert np.array_equal(a.timeseries.vx_rms_m, b.timeseries.vx_rms_m)
    # a snapshot hands back a simulation with its particles' own radii
    sim = run.simulation(-1)
    assert np.array_equal(sim.radius, snap.radius)


def test_checkpoint_radii_are_checked():
    sim = Simulation(RingConfig(**SIZED))
    ck = sim.checkpoint()
    assert State.from_checkpoint(ck).radius is not None
    for broken in ({k: v for k, v in ck.items() if k != "mass"},
                   {**ck, "radius": ck["radius"][:-1]},
                   {**ck, "mass": -ck["mass"]}):
        with pytest.raises(ConfigError, match="cannot be resumed"):
            State.from_checkpoint(broken)


def test_given_radii():
    cfg = RingConfig(n=40, lx=30.0, ly=30.0, rh_ratio=0.82)
    pos, vel, _, _ = initial_conditions(cfg)
    r = np.full(40, cfg.r_p)
    r[::2] *= 0.5
    sim = Simulation(cfg, pos=pos, vel=vel, radius=r)
    assert np.array_equal(sim.radius, r) and np.array_equal(sim.mass, 1.5 * (r / cfg.r_p) ** 3)
    # every radius r_p: the equal-sphere path
    assert Simulation(cfg, pos=pos, vel=vel, radius=np.full(40, cfg.r_p)).radius is None
    for bad, match in ((r * 2.5, "exceeds"), (r[:-1], "shape"), (-r, "positive")):
        with pytest.raises(ConfigError, match=match):
            Simulation(cfg, pos=pos, vel=vel, radius=bad)
    with pytest.raises(ConfigError, match="given particles"):
        Simulation(cfg, radius=r)
    # a config that draws radii, given particles without theirs: refused, not run as equal
    with pytest.raises(ConfigError, match="give the particles' radii"):
        Simulation(RingConfig(**SIZED), pos=pos, vel=vel)


def test_cli_sizes_and_their_errors(tmp_path):
    runner = CliRunner()
    out = tmp_path / "r.h5"
    res = runner.invoke(cli, ["run", "--tau", "0.3", "--lx", "30", "--size-distribution", "power",
                              "--size-ratio", "4", "--orbits", "0.02", "--integrator", "sei",
                              "-o", str(out)])
    assert res.exit_code == 0, res.output
    assert "radii" in res.output and open_run(out).particles is not None
    for args, key in ((["--size-ratio", "4"], "size_ratio"),
                      (["--size-distribution", "power", "--size-ratio", "0.5"], "size_ratio"),
                      (["--size-distribution", "power", "--size-index", "12"], "size_index")):
        res = runner.invoke(cli, ["run", "--tau", "0.3", "--lx", "30", *args,
                                  "-o", str(tmp_path / "x.h5")])
        assert res.exit_code == 2 and key in res.output
        assert len(res.output.strip().splitlines()) == 1
        assert not (tmp_path / "x.h5").exists()


@pytest.mark.parametrize("integrator, gravity, precision", [
    ("hermite", "direct", "float64"), ("hermite", "tree", "float64"),
    ("sei", "direct", "float64"), ("sei", "direct", "float32"), ("sei", "tree", "float64")])
def test_every_method_runs_a_mixture_with_its_masses(integrator, gravity, precision, tmp_path):
    cfg = RingConfig(**SIZED, integrator=integrator, gravity=gravity,
                     gravity_precision=precision, tree_theta=0.0, orbits=0.02)
    sim = Simulation(cfg)
    assert np.array_equal(sim.gravity.masses, sim.mass)
    # the masses reach the solver: particles of half the radius (an eighth of the mass) feel an
    # eighth of the gravity, at the same positions
    eq = cfg.replace(size_distribution="equal", size_ratio=1.0)
    full = Simulation(eq, pos=sim.pos, vel=sim.vel)
    half = Simulation(eq, pos=sim.pos, vel=sim.vel, radius=np.full(cfg.n, 0.5 * cfg.r_p))
    rtol = 1e-5 if precision == "float32" else 1e-12
    assert np.allclose(half.g, full.g / 8, rtol=rtol, atol=rtol * np.abs(full.g).max())
    run = sim.run(output=tmp_path / "r.h5")
    assert np.isfinite(run.snapshot(-1).pos).all() and run.timeseries.n_collisions.sum() >= 0
    assert np.array_equal(run.snapshot(-1).radius, sim.radius)
