"""Collisions of spheres with their own radii and masses (resolve_collisions_sized), against
references computed here from the physics alone.

For a pair i, j with n the unit vector from i to j, v = v_j - v_i, M = m_i + m_j: the centre-of-
mass velocity is kept, the relative velocity's normal part (v.n) n becomes -eps (v.n) n and its
tangential part is kept; then v_i = v_cm - (m_j / M) v, v_j = v_cm + (m_i / M) v. The overlap is
removed along n keeping the centre of mass: the new separation is (r_i + r_j) n about it. eps is
the law's at the impact's |v.n|, written here from the formulas (not taken from the code).
"""

import math

import numpy as np
import pytest
from conftest import on_one_and_two_threads

from ringbox.core.box import ShearingBox
from ringbox.core.collision_laws import BridgesRestitution, ConstantRestitution, PowerRestitution
from ringbox.core.kernels.collisions import (
    find_pairs_sized,
    resolve_collisions,
    resolve_collisions_sized,
)

SHEAR = 1.5
LX, LY = 20.0, 24.0
T = 0.4371  # a time with a shear offset well inside (1, LY - 1)

LAWS = {
    "constant": (ConstantRestitution(0.4), lambda v: 0.4),
    "bridges": (BridgesRestitution(0.05), lambda v: min(1.0, (v / 0.05) ** -0.234)),
    "power-floor": (PowerRestitution(0.02, 0.6, 0.35),
                    lambda v: max(0.35, min(1.0, (v / 0.02) ** -0.6))),
}


def expected(ri, rj, vi, vj, Ri, Rj, mi, mj, eps_of):
    """Post-collision (ri, rj, vi, vj) of an approaching, overlapping pair, and its eps."""
    r = rj - ri
    dist = np.linalg.norm(r)
    n = r / dist
    v = vj - vi
    vn = v @ n
    assert dist < Ri + Rj and vn < 0
    eps = eps_of(abs(vn))
    M = mi + mj
    vcm = (mi * vi + mj * vj) / M
    rcm = (mi * ri + mj * rj) / M
    v_new = v - (1 + eps) * vn * n
    sep = (Ri + Rj) * n
    return (rcm - mj / M * sep, rcm + mi / M * sep,
            vcm - mj / M * v_new, vcm + mi / M * v_new, eps)


def collide(pos, vel, radius, mass, law, offset=0.0, lx=LX, ly=LY, sweeps=1):
    pos = np.array(pos, dtype=float)
    vel = np.array(vel, dtype=float)
    eps_sum = np.zeros(1)
    out = resolve_collisions_sized(pos, vel, lx, ly, offset, np.asarray(radius, float),
                                   np.asarray(mass, float), law.kernel_args(), sweeps, eps_sum)
    return pos, vel, out, eps_sum[0]


def pair(impact, Ri, Rj, overlap=0.03, speed=0.37):
    """j approaching i along -x, impact parameter ``impact`` of the contact distance (in y),
    centres overlapping by ``overlap`` of Ri + Rj; i at rest peculiarly."""
    s = Ri + Rj
    dist = (1 - overlap) * s
    b = impact * s
    z = 0.04 * s
    r = np.array([math.sqrt(dist**2 - b**2 - z**2), b, z])
    vi = np.array([0.11, -0.07, 0.02])
    vj = vi + np.array([-speed, 0.0, 0.05])
    return r, vi, vj


@pytest.mark.parametrize("law", sorted(LAWS))
@pytest.mark.parametrize("impact", [0.0, 0.55])
@pytest.mark.parametrize("sizes", [(0.2, 0.4, 1.0, 8.0), (0.45, 0.15, 27.0, 1.0)])
def test_unequal_pair_exact(sizes, impact, law):
    """Head-on and oblique impacts of spheres 2:1 and 3:1 in radius (masses as r^3): the exact
    post-collision state, momentum, the normal relative velocity -eps(v_n) v_n, the tangential
    part, the centre of mass and the contact distance."""
    Ri, Rj, mi, mj = sizes
    kernel_law, eps_of = LAWS[law]
    r, vi, vj = pair(impact, Ri, Rj)
    ri = np.array([1.3, -2.1, 0.2])
    rj = ri + r
    pos, vel, (n_coll, max_overlap, changed, old_pos, old_vel), eps_sum = collide(
        [ri, rj], [vi, vj], [Ri, Rj], [mi, mj], kernel_law)
    ei, ej, ui, uj, eps = expected(ri, rj, vi, vj, Ri, Rj, mi, mj, eps_of)
    assert n_coll == 1
    assert eps_sum == pytest.approx(eps, rel=1e-14)
    assert max_overlap == pytest.approx(0.03, abs=1e-13)  # a fraction of Ri + Rj
    np.testing.assert_allclose(vel, [ui, uj], rtol=0, atol=2e-15)
    np.testing.assert_allclose(pos, [ei, ej], rtol=0, atol=4e-15)
    # momentum, to rounding: a few ulps of the largest momentum
    p0 = mi * vi + mj * vj
    p1 = mi * vel[0] + mj * vel[1]
    scale = max(mi, mj) * np.abs(np.array([vi, vj])).max()
    np.testing.assert_allclose(p1, p0, rtol=0, atol=8 * np.finfo(float).eps * scale)
    # the centre of mass stays where it was
    c0 = (mi * ri + mj * rj) / (mi + mj)
    c1 = (mi * pos[0] + mj * pos[1]) / (mi + mj)
    np.testing.assert_allclose(c1, c0, rtol=0, atol=1e-15 * 8)
    assert np.linalg.norm(pos[1] - pos[0]) == pytest.approx(Ri + Rj, abs=1e-14)
    n = r / np.linalg.norm(r)
    w0, w1 = vj - vi, vel[1] - vel[0]
    vn = w0 @ n
    assert w1 @ n == pytest.approx(-eps_of(abs(vn)) * vn, abs=1e-15)
    np.testing.assert_allclose(w1 - (w1 @ n) * n, w0 - vn * n, rtol=0, atol=1e-15)
    # each velocity changed along n only, by its partner's mass fraction of (1 + eps) v_n
    for q, m_other, sign in ((0, mj, 1), (1, mi, -1)):
        dv = vel[q] - [vi, vj][q]
        np.testing.assert_allclose(dv, sign * m_other / (mi + mj) * (1 + eps) * vn * n,
                                   rtol=0, atol=2e-15)
    assert sorted(changed.tolist()) == [0, 1]
    order = changed.tolist()
    np.testing.assert_array_equal(old_pos, np.array([ri, rj])[order])
    np.testing.assert_array_equal(old_vel, np.array([vi, vj])[order])


def test_unequal_head_on_by_hand():
    """Numbers worked by hand: radii 0.1 and 0.3 touching at 0.4, centres 0.38 apart along x, j
    (mass 3) closing on i (mass 1) at 1.0, eps 0.5: i gains 3/4 of 1.5, j loses 1/4 of it; i
    moves back 3/4 of the 0.02 overlap, j 1/4."""
    pos, vel, (n_coll, max_overlap, *_), eps_sum = collide(
        [[0.0, 0.0, 0.0], [0.38, 0.0, 0.0]], [[0.0, 0.0, 0.0], [-1.0, 0.0, 0.0]],
        [0.1, 0.3], [1.0, 3.0], ConstantRestitution(0.5))
    assert n_coll == 1 and eps_sum == 0.5
    assert max_overlap == pytest.approx(0.02 / 0.4, abs=1e-15)
    np.testing.assert_allclose(vel, [[-1.125, 0, 0], [-0.625, 0, 0]], rtol=0, atol=1e-15)
    np.testing.assert_allclose(pos, [[-0.015, 0, 0], [0.385, 0, 0]], rtol=0, atol=1e-15)


def test_receding_and_apart_pairs_untouched():
    r, vi, vj = pair(0.3, 0.1, 0.4)
    pos0 = np.array([[0.0, 0.0, 0.0], r])
    for vel0, radius in (([vi, vi - (vj - vi)], [0.1, 0.4]),   # overlapping, receding
                         ([vi, vj], [0.1, 0.36])):            # approaching, apart
        pos, vel, (n_coll, _ov, changed, *_), eps_sum = collide(
            pos0, vel0, radius, [1.0, 64.0], ConstantRestitution(0.5))
        assert n_coll == 0 and len(changed) == 0 and eps_sum == 0.0
        assert np.array_equal(pos, pos0) and np.array_equal(vel, np.array(vel0))


def image_pair(r, vi, vj, offset, xi, yi, z=0.1):
    """i at (xi, yi), j placed so that its nearest image sits at i + r moving with vj: beyond a
    radial face, j is that image brought back by one box (y + offset, vy + 1.5 lx per box)."""
    ri = np.array([xi, yi, z])
    img = ri + r
    k = 1 if img[0] >= LX / 2 else -1 if img[0] < -LX / 2 else 0
    rj = img - [k * LX, -k * offset, 0.0]
    uj = vj + [0.0, k * SHEAR * LX, 0.0]
    for p in (ri, rj):
        p[1] = (p[1] + LY / 2) % LY - LY / 2
    return ri, rj, uj, k


@pytest.mark.parametrize("side", [1, -1])
@pytest.mark.parametrize("corner", [False, True])
def test_unequal_pair_across_the_shearing_boundary(side, corner):
    """The pair straddling x = +-lx/2 (at a corner also y = +-ly/2) at a time with a shear
    offset gives the mid-box result through j's image."""
    Ri, Rj, mi, mj = 0.45, 0.15, 27.0, 1.0
    kernel_law, eps_of = LAWS["power-floor"]
    offset = ShearingBox(LX, LY).offset(T)
    r, vi, vj = pair(0.4, Ri, Rj)
    r, vj = side * r, vi + side * (vj - vi)
    flow = np.array([0.0, -SHEAR * side * (LX / 2 - 0.1), 0.0])
    vi, vj = vi + flow, vj + flow
    yi = side * (LY / 2 - 0.05) if corner else 3.3
    ri, rj, uj, k = image_pair(r, vi, vj, offset, side * (LX / 2 - 0.1), yi)
    assert k == side
    pos, vel, (n_coll, max_overlap, *_), eps_sum = collide(
        [ri, rj], [vi, uj], [Ri, Rj], [mi, mj], kernel_law, offset)
    ei, ej, wi, wj, eps = expected(np.zeros(3), r, vi, vj, Ri, Rj, mi, mj, eps_of)
    assert n_coll == 1 and eps_sum == pytest.approx(eps, rel=1e-14)
    assert max_overlap == pytest.approx(0.03, abs=1e-12)
    np.testing.assert_allclose(vel[0], wi, rtol=0, atol=1e-12)
    np.testing.assert_allclose(vel[1] - [0.0, k * SHEAR * LX, 0.0], wj, rtol=0, atol=1e-12)
    np.testing.assert_allclose(mi * vel[0] + mj * vel[1], mi * vi + mj * uj, rtol=0, atol=1e-11)
    sep = pos[1] - pos[0] + [k * LX, -k * offset, 0.0]
    sep[1] -= LY * np.round(sep[1] / LY)
    np.testing.assert_allclose(sep, ej - ei, rtol=0, atol=1e-12)
    shift = pos[0] - ri
    shift[1] -= LY * np.round(shift[1] / LY)
    np.testing.assert_allclose(shift, ei, rtol=0, atol=1e-12)  # i moved by mj / M of the overlap


def cluster(n, rng, spread=1.5):
    """A dense random cluster over the corner (lx/2, ly/2), wrapped into the box at T."""
    pos = rng.uniform(-spread, spread, (n, 3)) * [1, 1, 0.3] + [LX / 2, LY / 2, 0.0]
    vel = rng.normal(0, 0.3, (n, 3))
    vel[:, 1] -= SHEAR * pos[:, 0]
    ShearingBox(LX, LY).wrap(pos, vel, T)
    return pos, vel


@pytest.mark.parametrize("law", sorted(LAWS))
def test_equal_sizes_equal_the_uniform_kernel_bit_for_bit(law):
    """All radii r and masses m equal: the sized kernel is the uniform one with diameter 2 r,
    bit for bit (r + r = 2 r and m / (m + m) = 0.5 exactly in binary floating point, and the
    operations are the same in the same order), changed lists and eps sums included."""
    rng = np.random.default_rng(11)
    pos0, vel0 = cluster(300, rng)
    offset = ShearingBox(LX, LY).offset(T)
    r_p = 0.3
    args = LAWS[law][0].kernel_args()
    pu, vu, pz, vz = pos0.copy(), vel0.copy(), pos0.copy(), vel0.copy()
    eu, ez = np.zeros(1), np.zeros(1)
    uni = resolve_collisions(pu, vu, LX, LY, offset, 2 * r_p, args, 2, eu)
    siz = resolve_collisions_sized(pz, vz, LX, LY, offset, np.full(300, r_p), np.full(300, 1.5),
                                   args, 2, ez)
    assert uni[0] > 50 and uni[0] == siz[0] and uni[1] == siz[1]
    for a, b in zip(uni[2:], siz[2:], strict=True):
        assert np.array_equal(a, b)
    assert np.array_equal(pu, pz) and np.array_equal(vu, vz) and eu[0] == ez[0]


def test_many_unequal_collisions_conserve_momentum_and_list_the_changed():
    rng = np.random.default_rng(5)
    n = 300
    pos0, vel0 = cluster(n, rng)
    radius = rng.uniform(0.1, 0.4, n)
    mass = 1.5 * (radius / 0.3) ** 3
    offset = ShearingBox(LX, LY).offset(T)
    pos, vel, (n_coll, max_overlap, changed, old_pos, old_vel), eps_sum = collide(
        pos0, vel0, radius, mass, LAWS["bridges"][0], offset, sweeps=2)
    assert n_coll > 50
    assert 0 < eps_sum <= n_coll
    p0, p1 = (mass[:, None] * vel0).sum(0), (mass[:, None] * vel).sum(0)
    np.testing.assert_allclose(p1, p0, rtol=0, atol=1e-11 * np.abs(mass[:, None] * vel0).sum())
    assert len(set(changed.tolist())) == len(changed)
    np.testing.assert_array_equal(old_pos, pos0[changed])
    np.testing.assert_array_equal(old_vel, vel0[changed])
    same = np.ones(n, bool)
    same[changed] = False
    assert np.array_equal(pos[same], pos0[same]) and np.array_equal(vel[same], vel0[same])
    found = brute_force_overlaps(pos0, radius, LX, LY, offset)
    assert max_overlap == pytest.approx(max(1 - d / (radius[i] + radius[j])
                                            for (i, j), d in found.items()), abs=1e-14)


# --- detection ----------------------------------------------------------------------------------

def brute_force_overlaps(pos, radius, lx, ly, offset):
    """Every pair (i < j) with some image of j closer than radius_i + radius_j: all pairs over
    the images (k, m), k in -1..1, m in -2..2, at (x_j + k lx, y_j - k offset + m ly, z_j);
    {(i, j): distance}."""
    iu, ju = np.triu_indices(len(pos), 1)
    dr = pos[ju] - pos[iu]
    best = np.full(len(iu), np.inf)
    for k in (-1, 0, 1):
        for m in range(-2, 3):
            d = dr + [k * lx, -k * offset + m * ly, 0.0]
            best = np.minimum(best, np.sqrt(np.einsum("ij,ij->i", d, d)))
    sel = best < radius[iu] + radius[ju]
    return {(int(i), int(j)): float(d) for i, j, d in zip(iu[sel], ju[sel], best[sel],
                                                           strict=True)}


def wide_sizes(n, rng, lx, ly, offset):
    """n spheres, radii log-uniform over a factor 20 (0.03-0.6), a third of them in clusters
    at the box's corners and radial faces, the rest uniform; wrapped by the shear rule."""
    radius = np.exp(rng.uniform(np.log(0.03), np.log(0.6), n))
    pos = np.column_stack([rng.uniform(-lx / 2, lx / 2, n), rng.uniform(-ly / 2, ly / 2, n),
                           rng.normal(0, 0.3, n)])
    centres = np.array([(lx / 2, ly / 2), (-lx / 2, 0.3 * ly), (lx / 2, -0.1 * ly)])
    clus = rng.random(n) < 0.33
    pos[clus, :2] = centres[rng.integers(0, 3, clus.sum())] + rng.uniform(-1, 1, (clus.sum(), 2))
    vel = np.zeros_like(pos)
    ShearingBox(lx, ly).wrap(pos, vel, T)
    return pos, radius


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_detection_with_a_wide_size_range_finds_every_overlapping_pair(seed):
    rng = np.random.default_rng(seed)
    lx, ly = 14.0, 17.0
    offset = ShearingBox(lx, ly).offset(T)
    pos, radius = wide_sizes(900, rng, lx, ly, offset)
    want = brute_force_overlaps(pos, radius, lx, ly, offset)
    pairs, dist = find_pairs_sized(pos, lx, ly, offset, radius)
    got = {(int(i), int(j)): float(d) for (i, j), d in zip(pairs, dist, strict=True)}
    assert len(got) == len(pairs)  # each pair once
    assert len(want) > 100 and set(got) == set(want)
    across = sum(abs(pos[i, 0] - pos[j, 0]) > lx / 2 for i, j in got)
    assert across > 0  # some found through the shearing faces
    for key, d in want.items():
        assert got[key] == pytest.approx(d, rel=1e-12)
    # pairs sorted by i, and the same on one thread and two
    assert np.all(np.diff(pairs[:, 0]) >= 0)
    one, two = on_one_and_two_threads(lambda: find_pairs_sized(pos, lx, ly, offset, radius))
    assert all(np.array_equal(a, b) for a, b in zip(one, two, strict=True))


def test_sized_kernel_refuses_what_it_cannot_search():
    pos = np.zeros((2, 3))
    pos[1, 0] = 0.5
    vel = np.zeros((2, 3))
    law = ConstantRestitution(0.5).kernel_args()
    with pytest.raises(ValueError, match="one entry per particle"):
        resolve_collisions_sized(pos, vel, LX, LY, 0.0, np.ones(3), np.ones(2), law, 1)
    with pytest.raises(ValueError, match="one entry per particle"):
        resolve_collisions_sized(pos, vel, LX, LY, 0.0, np.ones(2), np.ones(3), law, 1)
    with pytest.raises(ValueError, match="positive"):
        find_pairs_sized(pos, LX, LY, 0.0, np.array([0.3, 0.0]))
    with pytest.raises(ValueError, match="three largest diameters"):
        find_pairs_sized(pos, LX, LY, 0.0, np.array([0.3, LX / 5]))
    pairs, dist = find_pairs_sized(np.zeros((0, 3)), LX, LY, 0.0, np.zeros(0))
    assert pairs.shape == (0, 2) and dist.shape == (0,)
