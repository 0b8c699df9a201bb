"""Bulk and local velocities from k nearest neighbours in the shearing box (Eq. 12, Fig. 11)."""

import numpy as np
import pytest

from ringbox.analysis.neighbours import (
    bulk_local_dispersions,
    bulk_velocity,
    local_velocity,
    nearest_neighbours,
)
from ringbox.core.box import ShearingBox

SHEAR = 1.5


def brute_force(pos, lx, ly, t, k, planar=False):
    """k nearest by explicit images: j at radial offset m lx is at (x + m lx, y - m offset)."""
    offset = (SHEAR * lx * t) % ly
    dims = 2 if planar else pos.shape[1]
    n = len(pos)
    best = np.full((n, n), np.inf)
    for m in (-2, -1, 0, 1, 2):
        d = pos[None, :, :dims] - pos[:, None, :dims]
        d[..., 0] += m * lx
        d[..., 1] -= m * offset
        d[..., 1] -= ly * np.round(d[..., 1] / ly)
        best = np.minimum(best, np.sqrt(np.sum(d * d, axis=-1)))
    np.fill_diagonal(best, np.inf)
    idx = np.argsort(best, axis=1, kind="stable")[:, :k]
    return np.take_along_axis(best, idx, axis=1), idx


def ring(n, lx, ly, rng, face_fraction=0.5):
    """Particles in the box, half of them within 2 r_h of a radial face, thin in z."""
    x = rng.uniform(-lx / 2, lx / 2, n)
    near = rng.random(n) < face_fraction
    x[near] = np.sign(x[near]) * (lx / 2 - rng.uniform(0, 2.0, near.sum()))
    x = np.clip(x, -lx / 2, np.nextafter(lx / 2, 0))
    return np.column_stack([x, rng.uniform(-ly / 2, ly / 2, n), rng.normal(0, 0.5, n)])


@pytest.mark.parametrize("t, planar", [(3.7, False), (11.15, True), (0.0, False)])
def test_shearing_neighbours_equal_brute_force(t, planar):
    rng = np.random.default_rng(int(10 * t))
    lx, ly = 20.0, 30.0
    pos = ring(400, lx, ly, rng)
    dist, idx = nearest_neighbours(pos, lx, ly, t, k=10, planar=planar)
    bd, bi = brute_force(pos, lx, ly, t, 10, planar=planar)
    assert np.allclose(dist, bd, atol=1e-12)
    assert np.array_equal(np.sort(idx, axis=1), np.sort(bi, axis=1))
    assert not np.any(idx == np.arange(len(pos))[:, None])
    # the shear matters: neighbours across the faces differ from an unsheared box's
    if t > 0:
        _, idx0 = nearest_neighbours(pos, lx, ly, 0.0, k=10, planar=planar)
        assert not np.array_equal(np.sort(idx, axis=1), np.sort(idx0, axis=1))


def test_sparse_particles_at_the_faces_widen_the_strip():
    # a dense clump in the middle sets a small first strip; sparse particles at the faces have
    # their 5 nearest across the boundary, further than that strip reaches
    rng = np.random.default_rng(3)
    lx, ly, t = 40.0, 40.0, 2.2
    clump = np.column_stack([rng.normal(0, 1.0, 800), rng.normal(0, 1.0, 800),
                             np.zeros(800)])
    sparse = np.column_stack([np.r_[rng.uniform(15, 19.99, 15), rng.uniform(-20, -15, 15)],
                              rng.uniform(-20, 20, 30), np.zeros(30)])
    pos = np.concatenate([clump, sparse])
    dist, idx = nearest_neighbours(pos, lx, ly, t, k=5)
    bd, bi = brute_force(pos, lx, ly, t, 5)
    assert np.allclose(dist, bd)
    assert np.array_equal(np.sort(idx, axis=1), np.sort(bi, axis=1))


def full_velocity(pos, u):
    v = u.copy()
    v[:, 1] -= SHEAR * pos[:, 0]
    return v


def test_uniform_bulk_flow_is_all_bulk():
    rng = np.random.default_rng(4)
    lx, ly, t = 30.0, 30.0, 5.0
    pos = ring(600, lx, ly, rng)
    flow = np.array([2.0, -1.0, 0.5])
    u = flow + 1e-3 * rng.normal(size=pos.shape)
    vel = full_velocity(pos, u)  # full velocities: the shear must be taken out
    bulk = bulk_velocity(pos, vel, lx, ly, t)
    assert np.allclose(bulk, flow, atol=2e-3)
    local = local_velocity(pos, vel, lx, ly, t)
    assert np.sqrt(np.mean(local**2)) < 2e-3
    disp = bulk_local_dispersions(pos, vel, lx, ly, t)
    assert disp["vx_bulk_rms"] == pytest.approx(2.0, rel=1e-3)
    assert disp["vy_bulk_rms"] == pytest.approx(1.0, rel=1e-3)
    assert disp["vz_local_rms"] < 2e-3
    # the images across the faces carry the originals' peculiar velocity: no jump of 1.5 lx
    assert np.allclose(bulk_velocity(pos, u, lx, ly, t, peculiar=True), bulk)


def test_random_velocities_split_as_eq13_predicts():
    # uncorrelated velocities: bulk variance s^2 / k, local s^2 (1 + 1/k) (Eq. 13's two parts)
    rng = np.random.default_rng(5)
    lx, ly, t, k = 60.0, 60.0, 1.0, 10
    pos = ring(3000, lx, ly, rng, face_fraction=0.1)
    s = np.array([2.0, 1.0, 0.5])
    u = s * rng.normal(size=pos.shape)
    # i left out of its own mean (include_self=False); the other reading: tests/test_eq12.py
    d = bulk_local_dispersions(pos, full_velocity(pos, u), lx, ly, t, k, include_self=False)
    for axis, sa in zip("xyz", s, strict=True):
        assert d[f"v{axis}_rms"] == pytest.approx(sa, rel=0.05)
        assert d[f"v{axis}_bulk_rms"] == pytest.approx(sa / np.sqrt(k), rel=0.1)
        assert d[f"v{axis}_local_rms"] == pytest.approx(sa * np.sqrt(1 + 1 / k), rel=0.05)


def test_too_few_particles_for_k_raises():
    rng = np.random.default_rng(6)
    pos = ring(12, 10.0, 10.0, rng)
    with pytest.raises(ValueError):
        nearest_neighbours(pos, 10.0, 10.0, 1.0, k=10)
    with pytest.raises(ValueError):
        nearest_neighbours(pos, 10.0, 10.0, 1.0, k=12)


def test_box_offset_convention():
    # the offset used is ShearingBox's (reduced mod ly)
    assert ShearingBox(20.0, 30.0).offset(3.7) == pytest.approx((1.5 * 20 * 3.7) % 30)
