"""Ray casting through the shearing-periodic sheet (analysis/occultation.py,
core/kernels/raycast.py): each expectation is computed here from the geometry, independently of
the shadow construction the kernel uses."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ringbox.analysis import occultation as oc
from ringbox.core.box import ShearingBox
from ringbox.core.units import SHEAR


def _direction(b_deg, phi_deg):
    b, p = math.radians(b_deg), math.radians(phi_deg)
    return np.array([math.cos(b) * math.cos(p), math.cos(b) * math.sin(p), math.sin(b)])


def _foot_at_distance(centre, b_deg, phi_deg, distance, across=True):
    """The foot (on z = 0) of a ray along (B, phi) whose line passes ``distance`` from
    ``centre``: the line through centre + distance e, e perpendicular to d (horizontal when
    ``across``, else in the vertical plane of d), taken down to z = 0."""
    d = _direction(b_deg, phi_deg)
    p = math.radians(phi_deg)
    e = np.array([-math.sin(p), math.cos(p), 0.0]) if across else np.cross(
        d, [-math.sin(p), math.cos(p), 0.0])
    e /= np.linalg.norm(e)
    q = np.asarray(centre, float) + distance * e
    s = -q[2] / d[2]
    foot = q + s * d
    return foot[0], foot[1]


@pytest.mark.parametrize("b,phi", [(90.0, 0.0), (30.0, 20.0), (5.0, 135.0), (2.0, -80.0)])
@pytest.mark.parametrize("across", [True, False])
def test_single_sphere_blocks_a_ray_just_inside_and_not_one_just_outside(b, phi, across):
    box = ShearingBox(40.0, 50.0)
    centre = np.array([[1.3, -2.1, 0.7]])
    r = 0.6
    sh = oc.shadows(centre, r, box, 0.0, b, phi)
    for distance, expected in ((0.0, True), (0.99 * r, True), (1.01 * r, False),
                               (3 * r, False)):
        fx, fy = _foot_at_distance(centre[0], b, phi, distance, across)
        fx, fy = box.lx * (((fx / box.lx) + 0.5) % 1 - 0.5), box.wrap_y(fy)
        assert sh.blocked([fx], [fy])[0] == expected, (distance, expected)


def test_a_slanted_ray_meets_the_image_across_the_shearing_boundary_where_it_is_at_that_time():
    """A particle high above the plane near x = -lx/2: a ray at low B looking radially meets it
    through the radial boundary, as its image at k = +1, at y - offset(t)."""
    box = ShearingBox(20.0, 30.0)
    z = 5.0 * math.tan(math.radians(20.0))  # the ray climbs to z over 5 r_h radially
    p = np.array([[-9.0, 4.0, z]])
    r = 0.5
    b, phi = 20.0, 0.0  # along +x, rising: from z = 0 it climbs z at x + z cot B
    t = 0.37
    image = box.image(p, 1, t)[0]  # x + lx, y - offset(t)
    # the foot of the ray through the image's centre
    fx = image[0] - z / math.tan(math.radians(b))
    fy = image[1]
    assert fx == pytest.approx(6.0)  # the foot is in the box, the image outside it
    assert image[0] > box.lx / 2
    fy = float(box.wrap_y(fy))
    assert oc.shadows(p, r, box, t, b, phi).blocked([fx], [fy])[0]
    # at another time the image has moved by SHEAR lx dt in y: the same ray misses it
    dt = 3 * r / (SHEAR * box.lx)
    assert not oc.shadows(p, r, box, t + dt, b, phi).blocked([fx], [fy])[0]
    # and the particle itself (k = 0) is not where the ray passes
    assert abs(fy - box.wrap_y(p[0, 1])) > 2 * r


@pytest.mark.parametrize("seed", range(4))
def test_the_compiled_rays_equal_a_brute_force_over_images_in_three_dimensions(seed):
    rng = np.random.default_rng(seed)
    box = ShearingBox(rng.uniform(10, 30), rng.uniform(10, 40))
    n = 50
    pos = np.column_stack([rng.uniform(-box.lx / 2, box.lx / 2, n),
                           rng.uniform(-box.ly / 2, box.ly / 2, n), rng.normal(0, 3, n)])
    radius = rng.uniform(0.2, 0.9, n)  # a size distribution
    t = rng.uniform(0, 50)
    for b, phi in ((90.0, 0.0), (rng.uniform(20, 80), rng.uniform(0, 360)),
                   (rng.uniform(3, 10), rng.uniform(-180, 180))):
        fx, fy = oc.ray_feet(box.lx, box.ly, 1500, rng)
        fast = oc.shadows(pos, radius, box, t, b, phi).blocked(fx, fy)
        slow = oc.blocked_reference(pos, radius, box, t, b, phi, fx, fy)
        assert 0 < fast.sum() < len(fx)
        np.testing.assert_array_equal(fast, slow)


def test_the_azimuth_turned_by_180_degrees_sees_the_ring_mirrored_in_its_mid_plane():
    """The line rising at B toward phi + 180 is the mirror image (z -> -z) of the line rising
    toward phi: the same feet are blocked by the mirrored particles. (So T has period 180
    degrees in the mean, for a ring symmetric about z = 0, and not snapshot by snapshot.)"""
    rng = np.random.default_rng(3)
    box = ShearingBox(30.0, 30.0)
    pos = np.column_stack([rng.uniform(-15, 15, 400), rng.uniform(-15, 15, 400),
                           rng.normal(0, 2, 400)])
    mirrored = pos * [1, 1, -1]
    fx, fy = oc.ray_feet(box.lx, box.ly, 20000, rng)
    for phi in (10.0, 77.0):
        turned = oc.shadows(pos, 0.5, box, 2.0, 12.0, phi + 180.0).blocked(fx, fy)
        mirror = oc.shadows(mirrored, 0.5, box, 2.0, 12.0, phi).blocked(fx, fy)
        same = oc.shadows(pos, 0.5, box, 2.0, 12.0, phi).blocked(fx, fy)
        assert (turned != mirror).sum() <= 2  # rounding at a shadow's rim at most
        assert (turned != same).sum() > 100  # and not the ring itself


def test_a_random_low_filling_layer_transmits_exp_of_minus_tau_over_sin_b():
    """Independent uniform particles: each covers a given foot with probability a / A
    (a = pi r^2 / sin B its shadow), so E[T] = (1 - a/A)^N exactly and -> exp(-tau / sin B).
    The realisation's own scatter is larger than the rays' sampling: judged on the spread of
    eight realisations."""
    box = ShearingBox(300.0, 300.0)
    n, r = 20000, 0.3
    tau = n * math.pi * r * r / (box.lx * box.ly)
    for b in (90.0, 30.0, 10.0, 4.0):
        Ts = []
        for seed in range(8):
            rng = np.random.default_rng(100 + seed)
            pos = np.column_stack([rng.uniform(-150, 150, n), rng.uniform(-150, 150, n),
                                   rng.uniform(-10, 10, n)])
            Ts.append(oc.transmission(pos, r, box, 1.0, b, 37.0, n_rays=200_000,
                                      seed=seed)[0])
        a = math.pi * r * r / math.sin(math.radians(b))
        exact = (1 - a / (box.lx * box.ly)) ** n
        err = np.std(Ts, ddof=1) / math.sqrt(len(Ts))
        assert abs(np.mean(Ts) - exact) < 4 * err, (b, np.mean(Ts), exact, err)
        assert abs(exact / math.exp(-tau / math.sin(math.radians(b))) - 1) < 2e-3


@pytest.mark.parametrize("b,phi", [(90.0, 0.0), (40.0, 0.0), (40.0, 90.0), (25.0, 33.0)])
def test_a_slab_of_spheres_on_a_square_grid_transmits_its_uncovered_area(b, phi):
    """A single layer z = 0 of spheres r on a square grid of side s: the shadows are disjoint
    ellipses of area pi r^2 / sin B while r / sin B < s / 2, so T = 1 - pi r^2 / (s^2 sin B)."""
    s, r, m = 2.0, 0.4, 15
    box = ShearingBox(m * s, m * s)
    g = (np.arange(m) + 0.5) * s - m * s / 2
    x, y = np.meshgrid(g, g, indexing="ij")
    pos = np.column_stack([x.ravel(), y.ravel(), np.zeros(m * m)])
    for t in (0.0, 1.234):  # a shift of the images by a non-multiple of s: still disjoint
        T, err = oc.transmission(pos, r, box, t, b, phi, n_rays=400_000)
        expected = 1 - math.pi * r * r / (s * s * math.sin(math.radians(b)))
        assert abs(T - expected) < 4 * err + 1e-9, (T, expected, err)


def test_T_does_not_depend_on_the_number_of_rays_beyond_the_sampling_error():
    rng = np.random.default_rng(5)
    box = ShearingBox(60.0, 80.0)
    n = 3000
    pos = np.column_stack([rng.uniform(-30, 30, n), rng.uniform(-40, 40, n),
                           rng.normal(0, 1.5, n)])
    for b, phi in ((90.0, 0.0), (15.0, 110.0)):
        results = [oc.transmission(pos, 0.5, box, 3.0, b, phi, n_rays=k, seed=k)
                   for k in (10_000, 100_000, 1_000_000)]
        ref, ref_err = results[-1]
        for T, err in results[:-1]:
            assert abs(T - ref) < 4 * math.hypot(err, ref_err), (b, T, ref)
        assert 0.05 < ref < 0.95


def test_ray_feet_cover_the_box_once():
    rng = np.random.default_rng(0)
    fx, fy = oc.ray_feet(10.0, 40.0, 10_000, rng)
    assert len(fx) == 10_000
    assert fx.min() >= -5 and fx.max() < 5 and fy.min() >= -20 and fy.max() < 20
    counts, _, _ = np.histogram2d(fx, fy, bins=(50, 200), range=((-5, 5), (-20, 20)))
    assert counts.min() == counts.max() == 1  # one foot per cell of the jittered grid


def test_the_occultation_profile_sees_an_opaque_radial_band_where_it_is():
    """A dense band of overlapping spheres at x in [2, 6] (all y): a face-on scan at 0.5 r_h
    bins reads T ~ 0 inside and 1 outside."""
    box = ShearingBox(20.0, 20.0)
    x, y = np.meshgrid(np.arange(2.3, 5.8, 0.35), np.arange(-10, 10, 0.35), indexing="ij")
    pos = np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])
    xc, T, err = oc.occultation_profile(pos, 0.3, box, 0.0, 90.0, 0.0, resolution=0.5,
                                        width=20.0, rays_per_bin=2000)
    assert len(xc) == 40 and np.all(err <= 0.5 / math.sqrt(2000) + 1e-12)
    assert np.all(T[(xc > 2.3) & (xc < 5.7)] < 0.05)
    assert np.all(T[(xc < 1.7) | (xc > 6.3)] == 1.0)
    tau = oc.optical_depth(T, 90.0)
    assert np.isinf(tau).sum() + (tau > 3).sum() > 0


def test_asymmetry_finds_the_azimuth_of_the_greatest_transmission():
    phi = np.arange(0, 360, 10.0)
    for phi0 in (0.0, 23.0, 103.0, 171.0):
        T = 0.3 + 0.1 * np.cos(2 * np.radians(phi - phi0))
        a = oc.asymmetry(phi, T, 20.0)
        assert abs(((a["phi_min"] - phi0 + 90) % 180) - 90) < 1e-9
        assert a["m2"] == pytest.approx(0.1 / 0.3)
        s = math.sin(math.radians(20.0))
        assert a["tau_min"] == pytest.approx(-s * math.log(T.max()))
        assert a["tau_max"] == pytest.approx(-s * math.log(T.min()))
    opaque = oc.asymmetry(phi, np.where(phi == 90, 0.0, 0.2), 10.0)
    assert opaque["tau_max"] is None and opaque["amplitude"] == 1.0
    with pytest.raises(ValueError):
        oc.asymmetry(phi, np.zeros_like(phi), 10.0)


def test_gaps_and_wakes_split_a_two_level_map():
    rng = np.random.default_rng(2)
    gap = rng.random((40, 40)) < 0.3
    tau = np.where(gap, 0.2 + 0.02 * rng.standard_normal((40, 40)), np.inf)
    tau[0, 0], gap[0, 0] = 3.0, False  # a wake pixel some light gets through
    out = oc.gaps_and_wakes(tau)
    assert out["gap_fraction"] == pytest.approx(gap.mean())
    assert out["tau_gap"] == pytest.approx(-math.log(np.exp(-tau[gap]).mean()))
    assert out["tau_wake"] == pytest.approx(-math.log(math.exp(-3.0) / (~gap).sum()))
    with pytest.raises(ValueError):
        oc.gaps_and_wakes(np.full((4, 4), 0.5))


def test_the_wake_model_fit_recovers_the_parameters_it_was_made_with():
    B = np.array([3.45, 10, 20, 30, 45, 60])
    P = np.arange(0, 180, 10.0)
    truth = (0.55, 0.09, 0.2, 104.0)
    T = oc.wake_model(B[:, None], P[None, :], *truth)
    fit = oc.fit_wake_model(B, P, T)
    got = (fit["gap_fraction"], fit["h_over_lambda"], fit["tau_gap"], fit["phi_wake"])
    np.testing.assert_allclose(got, truth, rtol=1e-4, atol=1e-4)
    assert fit["rms_residual"] < 1e-6


@pytest.mark.parametrize("b", [0.0, -5.0, 90.5, float("nan")])
def test_a_direction_outside_the_sky_above_the_ring_is_refused(b):
    with pytest.raises(ValueError, match="elevation"):
        oc.shadows(np.zeros((1, 3)), 0.5, ShearingBox(10, 10), 0.0, b, 0.0)


def test_bad_radii_and_ray_counts_are_refused():
    box = ShearingBox(10, 10)
    with pytest.raises(ValueError, match="radii"):
        oc.shadows(np.zeros((2, 3)), [0.5, 0.0], box, 0.0, 30.0, 0.0)
    with pytest.raises(ValueError, match="n_rays"):
        oc.transmission(np.zeros((1, 3)), 0.5, box, 0.0, 30.0, 0.0, n_rays=0)
    with pytest.raises(ValueError, match="resolution"):
        oc.occultation_profile(np.zeros((1, 3)), 0.5, box, 0.0, 30.0, 0.0, resolution=0)
