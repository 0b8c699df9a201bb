"""Impacts resolved at their contact time (``collision_backtrack``, issue 13 item 4): the exact
bounce of a pair that met within the step, the fallback to Eqs. 8-9 for a pair already
overlapping a step ago, a dense state where the end-of-step resolution leaves deep overlaps and
this one does not, and the run loop's guarantees (momentum, resume bit for bit)."""

from __future__ import annotations

import numpy as np
import pytest

from ringbox import RingConfig, Simulation, open_run
from ringbox.core.collision_laws import ConstantRestitution
from ringbox.core.kernels.collisions import resolve_collisions, resolve_collisions_sized

LAW = ConstantRestitution(0.5).kernel_args()
BOX = 40.0


def _pair(sep_end, vel_i, vel_j, direction):
    """Two particles about the box centre whose end-of-step separation is sep_end along the
    unit vector direction (j - i)."""
    n = np.asarray(direction, dtype=float) / np.linalg.norm(direction)
    pos = np.array([-0.5 * sep_end * n, 0.5 * sep_end * n])
    vel = np.array([vel_i, vel_j], dtype=float)
    return pos, vel


def test_a_head_on_pair_ends_where_a_bounce_at_contact_takes_it():
    d, u, tau0, eps = 1.2, 3.0, 0.01, 0.5
    # they touched tau0 ago and have since overlapped by u tau0
    pos, vel = _pair(d - u * tau0, [u / 2, 0, 0], [-u / 2, 0, 0], [1, 0, 0])
    n, depth, *_ = resolve_collisions(pos, vel, BOX, BOX, 0.0, d, LAW, 1, None, 0.05)
    assert n == 1 and depth == 0.0
    # by hand: at contact the velocities become -+ eps u / 2, and each moves so for tau0
    assert vel[:, 0] == pytest.approx([-eps * u / 2, eps * u / 2], rel=1e-12)
    assert pos[:, 0] == pytest.approx([-d / 2 - eps * u * tau0 / 2, d / 2 + eps * u * tau0 / 2],
                                      rel=1e-12)


def test_an_oblique_unequal_pair_bounces_with_the_normal_at_contact():
    # i heavy and at rest, j light, coming in along -x with an impact parameter b: at contact
    # the line of centres is (sqrt(D^2 - b^2), b) / D, not the end-of-step one
    ri, rj, eps, u, tau0, b = 0.6, 0.3, 0.5, 2.0, 0.02, 0.4
    D = ri + rj
    mi, mj = 1.5, 1.5 * (rj / ri) ** 3
    contact_j = np.array([np.sqrt(D * D - b * b), b, 0.0])
    end_j = contact_j + np.array([-u * tau0, 0.0, 0.0])
    pos = np.array([[0.0, 0.0, 0.0], end_j])
    vel = np.array([[0.0, 0.0, 0.0], [-u, 0.0, 0.0]])
    total = mi * vel[0] + mj * vel[1]
    com = (mi * pos[0] + mj * pos[1]) / (mi + mj)
    n, *_ = resolve_collisions_sized(pos, vel, BOX, BOX, 0.0, np.array([ri, rj]),
                                     np.array([mi, mj]), LAW, 1, None, 0.05)
    assert n == 1
    nrm = contact_j / D
    vn = -u * nrm[0]  # (v_j - v_i) . n
    want_vj = np.array([-u, 0, 0]) - (mi / (mi + mj)) * (1 + eps) * vn * nrm
    want_vi = (mj / (mi + mj)) * (1 + eps) * vn * nrm
    assert vel[1] == pytest.approx(want_vj, abs=1e-12) and vel[0] == pytest.approx(want_vi,
                                                                                  abs=1e-12)
    assert pos[1] == pytest.approx(contact_j + want_vj * tau0, abs=1e-12)
    assert pos[0] == pytest.approx(want_vi * tau0, abs=1e-12)
    assert mi * vel[0] + mj * vel[1] == pytest.approx(total, abs=1e-12)
    assert (mi * pos[0] + mj * pos[1]) / (mi + mj) == pytest.approx(com, abs=1e-12)


def test_a_pair_overlapping_a_step_ago_falls_back_to_eqs_8_9():
    d, u = 1.2, 1.0
    pos, vel = _pair(0.5 * d, [u / 2, 0, 0], [-u / 2, 0, 0], [1, 1, 0])  # tau0 = 0.6 > h
    ref_pos, ref_vel = pos.copy(), vel.copy()
    n0, depth0, *_ = resolve_collisions(ref_pos, ref_vel, BOX, BOX, 0.0, d, LAW, 1)
    n, depth, *_ = resolve_collisions(pos, vel, BOX, BOX, 0.0, d, LAW, 1, None, 0.05)
    assert n == n0 == 1 and depth == depth0 == pytest.approx(0.5)
    assert np.array_equal(pos, ref_pos) and np.array_equal(vel, ref_vel)


def _two_layers(n_side=12, gap=0.05, w=40.0):
    """Two sheets of particles a little apart in z, rushing at each other: in one SEI step of
    1e-3 orbit they move 0.25 r_h each, far into each other (one collision check a step: the
    end-of-step resolution is what is tested)."""
    cfg = RingConfig(n=2 * n_side * n_side, lx=30.0, ly=30.0, rh_ratio=0.82, epsilon=0.5,
                     gravity="none", integrator="sei", orbits=0.01, q_init_min=0.0,
                     collision_checks=1)
    d = 2 * cfg.r_p
    g = (np.arange(n_side) + 0.5) * (cfg.lx / n_side) - cfg.lx / 2
    x, y = np.meshgrid(g, g, indexing="ij")
    layer = np.column_stack([x.ravel(), y.ravel()])
    z = 0.5 * (d + gap)
    pos = np.vstack([np.column_stack([layer, np.full(len(layer), -z)]),
                     np.column_stack([layer, np.full(len(layer), z)])])
    vel = np.zeros_like(pos)
    vel[:, 1] = -1.5 * pos[:, 0]
    vel[: len(layer), 2], vel[len(layer):, 2] = w, -w
    return cfg, pos, vel


def _deepest(pos, d, lx, ly):
    dd = pos[:, None, :] - pos[None, :, :]
    dd[..., 0] -= lx * np.rint(dd[..., 0] / lx)
    dd[..., 1] -= ly * np.rint(dd[..., 1] / ly)
    r = np.sqrt(np.einsum("ijk,ijk->ij", dd, dd))
    np.fill_diagonal(r, np.inf)
    return float(max(0.0, 1.0 - r.min() / d))


def test_a_dense_two_layer_state_is_missed_at_the_end_of_the_step_but_not_at_contact():
    cfg, pos, vel = _two_layers()
    d = 2 * cfg.r_p
    half = len(pos) // 2
    found, gap = {}, {}
    for backtrack in (False, True):
        sim = Simulation(cfg.replace(collision_backtrack=backtrack), pos=pos, vel=vel)
        p0 = sim.vel.sum(axis=0)
        n_coll, found[backtrack] = sim.step(sim.timestep())
        assert n_coll == half  # every particle meets the one above or below it
        assert sim.vel.sum(axis=0) == pytest.approx(p0, abs=1e-9)
        assert np.all(sim.vel[:half, 2] < 0) and np.all(sim.vel[half:, 2] > 0)  # bounced
        assert _deepest(sim.pos, d, cfg.lx, cfg.ly) < 1e-9  # no pair left overlapping
        gap[backtrack] = sim.pos[half:, 2] - sim.pos[:half, 2]
    # Eqs. 8-9 at the end of the step find each pair deep in the other (0.37 of a diameter) and
    # part it to touching, as if it had bounced only now: the pair lags the bounce it missed;
    # at contact time it bounced when it touched, and has since drawn apart at eps times its
    # closing speed, by eps x that depth
    depth = found[False]
    assert depth > 0.3 and found[True] == 0.0
    assert gap[False] == pytest.approx(np.full(half, d), rel=1e-12)
    assert gap[True] == pytest.approx(np.full(half, d * (1 + 0.5 * depth)), rel=2e-3)


def test_backtracking_runs_resume_bit_for_bit(tmp_path):
    cfg = RingConfig(n=400, lx=40.0, ly=40.0, tau=None, rh_ratio=0.82, integrator="sei",
                     collision_backtrack=True, orbits=0.1, checkpoint_every=0.05,
                     snapshot_every=0.05)
    Simulation(cfg).run(output=tmp_path / "whole.h5")
    Simulation(cfg).run(orbits=0.05, output=tmp_path / "half.h5")
    Simulation.resume(tmp_path / "half.h5").run(orbits=0.1)
    a, b = open_run(tmp_path / "whole.h5"), open_run(tmp_path / "half.h5")
    assert np.array_equal(a.snapshot(-1).pos, b.snapshot(-1).pos)
    assert np.array_equal(a.timeseries.max_overlap, b.timeseries.max_overlap)
    assert a.ring_config().collision_backtrack is True
