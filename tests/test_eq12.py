"""Eq. 12's two readings: particle i counted among its own k nearest (``include_self``), or not.

With i counted, v_b,i = (v_i + sum of its k - 1 nearest others) / k; without, v_b,i = (sum of
its k nearest others) / k. The states below are built so that each answer is known by hand.
"""

import numpy as np
import pytest

from ringbox.analysis.neighbours import (
    INCLUDE_SELF,
    K_NEAREST,
    bulk_local_dispersions,
    bulk_velocity,
    local_velocity,
    nearest_neighbours,
)
from ringbox.core.box import ShearingBox

LX = LY = 60.0
SPACING = 10.0  # cluster centres: far apart against the cluster's size
CLUSTER_RADIUS = 0.3  # members lie on a circle this big: every mate is nearer than any stranger


def clusters(size, t):
    """Clusters of ``size`` particles on a 6 x 6 lattice of centres; the column at x = -lx/2
    straddles the radial faces, so half of each of its clusters is stored across the boundary
    (wrapped as ShearingBox.wrap does: x -+ lx with y +- offset). Member m of cluster c
    has peculiar velocity w_c + (m, -2 m, 0.5 m): known per-cluster bulk w_c, and member
    offsets that do not sum to zero. Returns (pos, u, cluster index, member index)."""
    rng = np.random.default_rng(size)
    centres = [(-LX / 2 + SPACING * i, -LY / 2 + 5.0 + SPACING * j)
               for i in range(6) for j in range(6)]
    w = rng.normal(0.0, 3.0, (len(centres), 3))
    offset = ShearingBox(LX, LY).offset(t)
    pos, u, cl, mem = [], [], [], []
    for c, (cx, cy) in enumerate(centres):
        for m in range(size):
            a = 2 * np.pi * (m + 0.25) / size  # no member exactly on the face
            x = cx + CLUSTER_RADIUS * np.cos(a)
            y = cy + CLUSTER_RADIUS * np.sin(a)
            if x >= LX / 2:
                x, y = x - LX, y + offset
            elif x < -LX / 2:
                x, y = x + LX, y - offset
            y = (y + LY / 2) % LY - LY / 2
            pos.append((x, y, 0.0))
            u.append(w[c] + np.array([m, -2.0 * m, 0.5 * m]))
            cl.append(c)
            mem.append(m)
    return np.array(pos), np.array(u), np.array(cl), np.array(mem)


MEMBER = np.array([1.0, -2.0, 0.5])  # member m's velocity offset is m * MEMBER


@pytest.mark.parametrize("t", [0.0, 2.3])
def test_clusters_of_ten(t):
    # k = 10 with i counted: the 10 are exactly i's cluster, so v_b = w_c + mean_m(m) MEMBER =
    # w_c + 4.5 MEMBER and v_l = (m - 4.5) MEMBER for every member
    pos, u, cl, mem = clusters(10, t)
    w = u - mem[:, None] * MEMBER
    bulk = bulk_velocity(pos, u, LX, LY, t, 10, peculiar=True, include_self=True)
    assert np.allclose(bulk, w + 4.5 * MEMBER, atol=1e-12)
    local = local_velocity(pos, u, LX, LY, t, 10, peculiar=True, include_self=True)
    assert np.allclose(local, (mem - 4.5)[:, None] * MEMBER, atol=1e-12)
    # the rms over m = 0..9 of (m - 4.5) is sqrt(8.25)
    d = bulk_local_dispersions(pos, u, LX, LY, t, 10, peculiar=True, include_self=True)
    assert d["vx_local_rms"] == pytest.approx(np.sqrt(8.25) * 1.0)
    assert d["vy_local_rms"] == pytest.approx(np.sqrt(8.25) * 2.0)
    # left out, its 9 nearest others are its 9 mates: v_b = w_c + (45 - m) / 9 MEMBER
    # (sum over m' = 0..9 of m' is 45) and v_l = (m - (45 - m) / 9) MEMBER = (10 m - 45) / 9
    bulk9 = bulk_velocity(pos, u, LX, LY, t, 9, peculiar=True, include_self=False)
    assert np.allclose(bulk9, w + ((45 - mem) / 9)[:, None] * MEMBER, atol=1e-12)
    local9 = local_velocity(pos, u, LX, LY, t, 9, peculiar=True, include_self=False)
    assert np.allclose(local9, ((10 * mem - 45) / 9)[:, None] * MEMBER, atol=1e-12)


@pytest.mark.parametrize("t", [0.0, 2.3])
def test_clusters_of_eleven(t):
    # k = 10 with i left out: the 10 are i's 10 mates, v_b = w_c + (55 - m) / 10 MEMBER (sum of
    # m' = 0..10 is 55) and v_l = (11 m - 55) / 10 MEMBER = 1.1 (m - 5) MEMBER
    pos, u, cl, mem = clusters(11, t)
    w = u - mem[:, None] * MEMBER
    bulk = bulk_velocity(pos, u, LX, LY, t, 10, peculiar=True, include_self=False)
    assert np.allclose(bulk, w + ((55 - mem) / 10)[:, None] * MEMBER, atol=1e-12)
    local = local_velocity(pos, u, LX, LY, t, 10, peculiar=True, include_self=False)
    assert np.allclose(local, (1.1 * (mem - 5))[:, None] * MEMBER, atol=1e-12)
    # rms over m = 0..10 of (m - 5) is sqrt(10)
    d = bulk_local_dispersions(pos, u, LX, LY, t, 10, peculiar=True, include_self=False)
    assert d["vx_local_rms"] == pytest.approx(1.1 * np.sqrt(10.0))
    # with i counted and k = 11: the whole cluster, v_b = w_c + 5 MEMBER, v_l = (m - 5) MEMBER
    d11 = bulk_local_dispersions(pos, u, LX, LY, t, 11, peculiar=True, include_self=True)
    assert d11["vx_local_rms"] == pytest.approx(np.sqrt(10.0))
    assert d11["vz_local_rms"] == pytest.approx(0.5 * np.sqrt(10.0))
    bulk11 = bulk_velocity(pos, u, LX, LY, t, 11, peculiar=True, include_self=True)
    assert np.allclose(bulk11, w + 5 * MEMBER, atol=1e-12)


def test_default_reading_counts_the_particle_itself():
    # the default is the reading docs/validation/eq12.md chose; on clusters of ten it gives the
    # whole cluster's mean (w_c + 4.5 MEMBER), which the other reading cannot
    assert INCLUDE_SELF is True
    assert K_NEAREST == 10
    pos, u, _, mem = clusters(10, 1.0)
    w = u - mem[:, None] * MEMBER
    assert np.allclose(bulk_velocity(pos, u, LX, LY, 1.0, peculiar=True), w + 4.5 * MEMBER)
    d = bulk_local_dispersions(pos, u, LX, LY, 1.0, peculiar=True)
    assert d == bulk_local_dispersions(pos, u, LX, LY, 1.0, peculiar=True, include_self=True)


def random_state(n, rng, lx=60.0, ly=60.0):
    pos = np.column_stack([rng.uniform(-lx / 2, lx / 2, n), rng.uniform(-ly / 2, ly / 2, n),
                           rng.normal(0.0, 0.5, n)])
    return pos, lx, ly


def test_counting_itself_is_a_rescaled_k_minus_one_mean():
    # v_i - (v_i + S) / k = (k - 1) / k (v_i - S / (k - 1)), S the sum over the k - 1 nearest
    # others: the two readings differ by exactly this, whatever the velocities
    rng = np.random.default_rng(7)
    pos, lx, ly = random_state(800, rng)
    u = rng.normal(size=pos.shape) + np.sin(pos[:, :1] / 5.0)  # correlated in x, too
    k, t = 10, 3.3
    with_self = local_velocity(pos, u, lx, ly, t, k, peculiar=True, include_self=True)
    without = local_velocity(pos, u, lx, ly, t, k - 1, peculiar=True, include_self=False)
    assert np.allclose(with_self, (k - 1) / k * without, atol=1e-12)
    dist, idx = nearest_neighbours(pos, lx, ly, t, k, include_self=True)
    d9, i9 = nearest_neighbours(pos, lx, ly, t, k - 1)
    assert np.array_equal(idx[:, 0], np.arange(len(pos))) and np.all(dist[:, 0] == 0.0)
    assert np.array_equal(idx[:, 1:], i9) and np.array_equal(dist[:, 1:], d9)


@pytest.mark.parametrize("include_self, local_factor", [
    (True, np.sqrt(1 - 1 / 10)),  # v_l = (1 - 1/k) v_i - S_(k-1) / k: (k-1)^2/k^2 + (k-1)/k^2
    (False, np.sqrt(1 + 1 / 10)),  # v_l = v_i - S_k / k: 1 + k / k^2
])
def test_random_velocities_both_readings(include_self, local_factor):
    # uncorrelated velocities of dispersion s: bulk s / sqrt(k) either way (a mean of k
    # independent values), local s local_factor; the readings' local parts differ by 10%
    rng = np.random.default_rng(11)
    pos, lx, ly = random_state(4000, rng)
    s = np.array([2.0, 1.0, 0.5])
    u = s * rng.normal(size=pos.shape)
    k = 10
    d = bulk_local_dispersions(pos, u, lx, ly, 1.7, k, peculiar=True, include_self=include_self)
    for axis in "xyz":
        total = d[f"v{axis}_rms"]
        assert d[f"v{axis}_local_rms"] / total == pytest.approx(local_factor, rel=0.02)
        assert d[f"v{axis}_bulk_rms"] / total == pytest.approx(1 / np.sqrt(k), rel=0.06)
    # Eq. 13 closes with i counted (bulk and local are then uncorrelated: cov = s^2 ((k-1)/k^2
    # - (k-1)/k^2) = 0); left out it overshoots by 2 / k (cross term -s^2 / k)
    closure = (d["vx_bulk_rms"] ** 2 + d["vx_local_rms"] ** 2) / d["vx_rms"] ** 2
    assert closure == pytest.approx(1.0 if include_self else 1 + 2 / k, abs=0.04)


def test_include_self_bounds():
    rng = np.random.default_rng(12)
    pos, lx, ly = random_state(30, rng, 10.0, 10.0)
    u = rng.normal(size=pos.shape)
    # k = 1 counting itself: the bulk is the particle's own velocity, nothing is local
    assert np.array_equal(bulk_velocity(pos, u, lx, ly, 0.5, 1, peculiar=True,
                                        include_self=True), u)
    assert np.all(local_velocity(pos, u, lx, ly, 0.5, 1, peculiar=True,
                                 include_self=True) == 0.0)
    for k in (0, 31):
        with pytest.raises(ValueError):
            nearest_neighbours(pos, lx, ly, 0.5, k, include_self=True)
