"""The viscosity and the energy budget (core/transport.py) through a run: the translational
flux of a state with a known correlation, the exact energy identity of a non-gravitating run,
the columns in the timeseries, ``analyze`` and the figure."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ringbox import RingConfig, Simulation, open_run
from ringbox.core import transport, units
from ringbox.core.box import peculiar
from ringbox.paper import summary


def test_translational_flux_of_a_known_correlation():
    """u_y = 0.3 u_x + noise: sum m u_x u_y is m (0.3 sum u_x^2 + sum u_x noise), computed
    here from the peculiar velocities the state was built from (shear added by hand)."""
    rng = np.random.default_rng(1)
    n = 5000
    pos = rng.uniform(-20, 20, (n, 3))
    ux = rng.normal(0, 1.0, n)
    uy = 0.3 * ux + rng.normal(0, 0.5, n)
    vel = np.column_stack([ux, uy - 1.5 * pos[:, 0], rng.normal(0, 1, n)])
    expected = units.MASS * np.sum(ux * uy)
    assert transport.translational_flux(peculiar(pos, vel)) == pytest.approx(expected, rel=1e-12)
    mass = rng.uniform(0.1, 2.0, n)
    assert transport.translational_flux(peculiar(pos, vel), mass) == pytest.approx(
        np.sum(mass * ux * uy), rel=1e-12)
    # and the viscosity is that over 1.5 Omega M: 0.3 <u_x^2> / 1.5 for this state
    cols = transport.sample_columns(peculiar(pos, vel), None, 0.0, 0.0, 0.0, 0.0, math.nan)
    assert cols["nu_trans"] == pytest.approx(np.mean(ux * uy) / 1.5, rel=1e-12)
    assert math.isnan(cols["nu_coll"]) and math.isnan(cols["dissipation"])


def test_sample_columns_rates_and_heating():
    pos = np.zeros((4, 3))
    vel = np.zeros((4, 3))
    cols = transport.sample_columns(peculiar(pos, vel), None, grav_flux=-3.0, coll_flux=12.0,
                                    dissipated=6.0, overlap_work=0.6, dt=2.0)
    m = 4 * units.MASS
    assert cols["nu_grav"] == pytest.approx(-3.0 / (1.5 * m))
    assert cols["nu_coll"] == pytest.approx(12.0 / 2.0 / (1.5 * m))
    assert cols["nu_total"] == pytest.approx(cols["nu_grav"] + cols["nu_coll"])
    assert cols["heating"] == pytest.approx(1.5**2 * cols["nu_total"])
    assert cols["dissipation"] == pytest.approx(6.0 / 2.0 / m)
    assert cols["overlap_work"] == pytest.approx(0.6 / 2.0 / m)


def _energy(pos, vel, mass=units.MASS):
    """Peculiar kinetic plus vertical energy of the box (Omega = 1)."""
    u = peculiar(pos, vel)
    return float(0.5 * mass * (np.sum(u * u) + np.sum(pos[:, 2] ** 2)))


@pytest.mark.parametrize("checks", [1, 4])
def test_energy_identity_of_a_non_gravitating_run(tmp_path, checks):
    """Without self-gravity SEI's drift is the exact free epicycle, whose peculiar energy
    changes only by 1.5 Omega sum m u_x u_y; impacts and overlap removal change it by the
    tallies. So between two snapshots E changes by the integral of the translational heating
    (trapezoid over samples every step) plus the impacts' SHEAR x flux, less their
    dissipation, plus the overlap work: every term from the run's own columns, E from its
    snapshots."""
    cfg = RingConfig(n=300, tau=0.6, epsilon=0.5, rh_ratio=0.82, gravity="none",
                     integrator="sei", seed=4, orbits=0.3, sample_every=0.001,
                     snapshot_every=0.1, checkpoint_every=0.3, collision_checks=checks)
    run = Simulation(cfg).run(output=tmp_path / "e.h5")
    ts = run.timeseries
    m_total = cfg.n * units.MASS
    assert np.isnan(ts.nu_coll[0]) and np.all(np.isfinite(ts.nu_coll[1:]))
    assert np.sum(ts.n_collisions) > 100
    assert np.all(ts.dissipation[1:] >= 0) and np.all(ts.nu_grav == 0)
    s0, s1 = run.snapshot(0), run.snapshot(-1)
    sel = (ts.t >= s0.t - 1e-9) & (ts.t <= s1.t + 1e-9)
    t = ts.t[sel]
    trans_heat = units.SHEAR**2 * ts.nu_trans[sel] * m_total  # 1.5 sum m u_x u_y
    continuous = float(np.sum(0.5 * (trans_heat[1:] + trans_heat[:-1]) * np.diff(t)))
    dt = np.diff(t)
    coll_heat = units.SHEAR**2 * ts.nu_coll[sel][1:] * m_total * dt
    impulsive = float(np.sum(coll_heat + (ts.overlap_work[sel][1:]
                                          - ts.dissipation[sel][1:]) * m_total * dt))
    de = _energy(s1.pos, s1.vel) - _energy(s0.pos, s0.vel)
    dissipated = float(np.sum(ts.dissipation[sel][1:] * m_total * dt))
    # the identity closes to the trapezoid's error, far below each of its terms
    assert abs(de - (continuous + impulsive)) < 0.01 * dissipated
    assert abs(impulsive) > 0.05 * dissipated  # the test sees the impulsive terms


def test_columns_analyze_and_figure(tmp_path):
    cfg = RingConfig(n=400, tau=0.5, epsilon=0.5, rh_ratio=0.82, seed=2, integrator="sei",
                     gravity="direct", orbits=1.0, snapshot_every=0.5)
    path = tmp_path / "v.h5"
    Simulation(cfg).run(output=path)
    run = open_run(path)
    for col in transport.COLUMNS:
        assert col in run.timeseries
        assert np.all(np.isfinite(run.timeseries[col][1:]))
    out = summary.summarize(path, t_min_orbits=0.3)
    for key in ("nu_trans", "nu_coll", "nu_grav", "nu_total", "energy_balance"):
        assert out[key] is not None and out[key + "_err"] is not None
    assert out["nu_total"] == pytest.approx(out["nu_trans"] + out["nu_coll"] + out["nu_grav"],
                                            rel=1e-9)
    assert out["nu_coll"] > 0 and out["dissipation"] > 0
    from ringbox import plots

    fig = plots.FIGURES["viscosity"](run)
    assert len(fig.axes) == 2


def test_record_viscosity_false_writes_no_columns(tmp_path):
    cfg = RingConfig(n=200, tau=0.4, seed=1, integrator="sei", orbits=0.05,
                     record_viscosity=False)
    run = Simulation(cfg).run(output=tmp_path / "off.h5")
    assert "nu_total" not in run.timeseries
    out = summary.summarize(tmp_path / "off.h5", t_min_orbits=0.0)
    assert out["nu_total"] is None and "record_viscosity" in out["notes"]["nu_total"]


def test_a_file_from_before_the_viscosity_resumes_with_it(tmp_path):
    """A run file written before the viscosity columns (and the checkpoint's tallies) existed
    resumes: the columns are added, NaN before; the first row after the resume has no interval
    for its rates (NaN), and every later row is the run that never stopped, bit for bit."""
    import h5py

    cfg = RingConfig(n=80, lx=24.0, ly=24.0, integrator="sei", checkpoint_every=0.02,
                     snapshot_every=0.02, sample_every=0.005)
    ref = Simulation(cfg).run(orbits=0.04, output=tmp_path / "ref.h5")
    old = tmp_path / "old.h5"
    Simulation(cfg).run(orbits=0.02, output=old)
    with h5py.File(old, "r+") as f:
        for col in transport.COLUMNS:
            del f[f"timeseries/{col}"]
        for key in ("flux_since_sample", "dissipated_since_sample",
                    "overlap_work_since_sample", "t_last_sample"):
            del f["checkpoint"].attrs[key]
    n_old = open_run(old).timeseries.n_rows
    ts = Simulation.resume(old).run(orbits=0.04).timeseries
    want = ref.timeseries
    assert np.all(np.isnan(ts.nu_total[:n_old]))
    assert np.isnan(ts.nu_coll[n_old]) and np.isfinite(ts.nu_trans[n_old])
    for col in transport.COLUMNS:
        assert np.array_equal(ts[col][n_old + 1:], want[col][n_old + 1:]), col


METHODS = [("hermite", "direct", "float64"), ("hermite", "tree", "float64"),
           ("hermite", "none", "float64"), ("sei", "direct", "float64"),
           ("sei", "direct", "float32"), ("sei", "tree", "float64"), ("sei", "none", "float64")]


@pytest.mark.parametrize(("integrator", "gravity", "precision"), METHODS)
def test_every_integrator_and_solver_records_the_viscosity(tmp_path, integrator, gravity,
                                                           precision):
    """Each integrator x solver writes the columns, finite after the first row, the total the
    sum of its parts; the gravitational part is the solver's own stress of the state sampled
    (the last sample is the end state, whose snapshot the file holds)."""
    cfg = RingConfig(n=150, tau=0.8, epsilon=0.5, rh_ratio=0.82, seed=5, integrator=integrator,
                     gravity=gravity, gravity_precision=precision, orbits=0.03,
                     sample_every=0.01)
    sim = Simulation(cfg)
    run = sim.run(output=tmp_path / "m.h5")
    ts = run.timeseries
    for col in transport.COLUMNS:
        assert np.all(np.isfinite(ts[col][1:])), col
    assert np.allclose(ts.nu_total, ts.nu_trans + ts.nu_coll + ts.nu_grav, equal_nan=True)
    last = run.snapshot(-1)
    w = sim.gravity.stress(last.pos, last.vel, last.t)
    assert ts.nu_grav[-1] == pytest.approx(w[1] / (1.5 * cfg.n * units.MASS), rel=1e-12,
                                           abs=1e-300)
    if gravity != "none":
        assert ts.nu_grav[-1] != 0.0


def test_sized_particles_and_a_velocity_dependent_law(tmp_path):
    """With a size distribution the flux is weighted by the particles' own masses (the
    translational part here from the file's radii and masses, independently), and a
    velocity-dependent restitution law keeps dissipation positive."""
    cfg = RingConfig(n=300, tau=0.6, rh_ratio=0.82, seed=3, integrator="sei", gravity="tree",
                     size_distribution="power", size_ratio=4.0, size_index=3.0,
                     restitution="bridges", restitution_vc=0.05, orbits=0.05,
                     sample_every=0.01)
    run = Simulation(cfg).run(output=tmp_path / "s.h5")
    ts = run.timeseries
    assert np.all(ts.dissipation[1:] > 0) and np.all(np.isfinite(ts.nu_coll[1:]))
    last = run.snapshot(-1)
    u = peculiar(last.pos, last.vel)
    want = np.sum(last.mass * u[:, 0] * u[:, 1]) / (1.5 * np.sum(last.mass))
    assert ts.nu_trans[-1] == pytest.approx(want, rel=1e-9)
