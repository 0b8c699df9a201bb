"""The paper's nine-subregion gravity window (kernels/subregion.py, gravity = "subregion"):
held to a numpy sum over explicit images in each particle's subregion window, to the
nearest-image sum where the two windows coincide, and to the thread count."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import on_one_and_two_threads
from test_gravity import GM, SHEAR, exact_offset, kernel, particles, rel_err

from ringbox import RingConfig, Simulation
from ringbox.core.box import ShearingBox
from ringbox.core.kernels.subregion import SUBREGIONS, gravity_subregion, gravity_subregion_acc32

LX, LY = 24.0, 30.0


def centres(u, length):
    """Each coordinate's subregion centre (numpy, no ringbox code)."""
    width = length / SUBREGIONS
    k = np.clip(np.floor((u + length / 2) / width), 0, SUBREGIONS - 1)
    return -length / 2 + (k + 0.5) * width


def brute_force_subregion(pos, vel, lx, ly, t, masses=None, gm=GM):
    """acc, jerk with j's image chosen inside the box-sized window centred on i's subregion,
    each term times masses[j] (None: 1) and gm."""
    n = len(pos)
    w = np.ones(n) if masses is None else np.asarray(masses)
    off = exact_offset(lx, ly, t)
    c = np.column_stack([centres(pos[:, 0], lx), centres(pos[:, 1], ly)])
    acc = np.zeros_like(pos)
    jerk = np.zeros_like(pos)
    for i in range(n):
        for j in range(n):
            if i == j:
                continue
            hits = 0
            for k in range(-2, 3):
                for m in range(-2, 3):
                    x = pos[j, 0] + k * lx
                    y = pos[j, 1] - k * off + m * ly
                    if not (-lx / 2 <= x - c[i, 0] < lx / 2 and -ly / 2 <= y - c[i, 1] < ly / 2):
                        continue
                    hits += 1
                    r = np.array([x, y, pos[j, 2]]) - pos[i]
                    v = vel[j] - vel[i]
                    v[1] -= SHEAR * k * lx
                    r2 = r @ r
                    acc[i] += gm * w[j] * r / r2**1.5
                    jerk[i] += gm * w[j] * (v / r2**1.5 - 3.0 * (r @ v) * r / r2**2.5)
            assert hits == 1  # one image of j in i's window
    return acc, jerk


def subregion_kernel(pos, vel, t, lx=LX, ly=LY):
    acc = np.full_like(pos, np.nan)
    jerk = np.full_like(pos, np.nan)
    gravity_subregion(pos, vel, lx, ly, ShearingBox(lx, ly).offset(t), GM, acc, jerk)
    return acc, jerk


@pytest.mark.parametrize("t", [0.0, 0.37, 5.1])
def test_subregion_equals_its_brute_force(t):
    pos, vel = particles(120, seed=4, lx=LX, ly=LY)
    acc, jerk = subregion_kernel(pos, vel, t)
    ref_acc, ref_jerk = brute_force_subregion(pos, vel, LX, LY, t)
    assert rel_err(acc, ref_acc) < 1e-11
    assert rel_err(jerk, ref_jerk) < 1e-10
    # and it is another rule than the nearest image's: some particles feel a far image
    assert rel_err(acc, kernel(pos, vel, t, LX, LY)[0]) > 1e-3


def test_a_particle_at_its_subregions_centre_feels_the_nearest_images():
    """Where the two windows coincide (the particle sits at its subregion's centre), the two
    rules sum the same images."""
    pos, vel = particles(150, seed=9, lx=LX, ly=LY)
    cx, cy = centres(pos[:, 0], LX), centres(pos[:, 1], LY)
    at_centre = np.arange(0, 150, 10)
    pos[at_centre, 0], pos[at_centre, 1] = cx[at_centre], cy[at_centre]
    t = 0.8
    acc, jerk = subregion_kernel(pos, vel, t)
    ref_acc, ref_jerk = kernel(pos, vel, t, LX, LY)
    assert rel_err(acc[at_centre], ref_acc[at_centre]) < 1e-12
    assert rel_err(jerk[at_centre], ref_jerk[at_centre]) < 1e-12
    others = np.setdiff1d(np.arange(150), at_centre)
    assert rel_err(acc[others], ref_acc[others]) > 1e-3


@pytest.mark.parametrize("t", [0.0, 5.1])
def test_subregion_float32_is_the_float64_sum_to_float32s_error(t):
    """As for the nearest image's float32 kernel (docs/validation/accuracy.md): relative
    errors of order 1e-6, those of positions rounded to float32."""
    pos, vel = particles(400, seed=6, lx=LX, ly=LY)
    ref = subregion_kernel(pos, vel, t)[0]
    acc = np.full_like(pos, np.nan)
    gravity_subregion_acc32(pos, LX, LY, ShearingBox(LX, LY).offset(t), GM, acc)
    err = np.linalg.norm(acc - ref, axis=1) / np.linalg.norm(ref, axis=1)
    assert np.median(err) < 3e-6 and err.max() < 1e-4


def test_subregion_does_not_depend_on_the_thread_count():
    pos, vel = particles(300, seed=2, lx=LX, ly=LY)
    one, two = on_one_and_two_threads(lambda: subregion_kernel(pos, vel, 1.7))
    np.testing.assert_array_equal(one[0], two[0])
    np.testing.assert_array_equal(one[1], two[1])

    def acc32():
        acc = np.empty_like(pos)
        gravity_subregion_acc32(pos, LX, LY, ShearingBox(LX, LY).offset(1.7), GM, acc)
        return acc

    one, two = on_one_and_two_threads(acc32)
    np.testing.assert_array_equal(one, two)


def test_a_run_with_the_papers_window_resumes_bit_for_bit(tmp_path):
    cfg = dict(n=200, tau=1.0, epsilon=0.4, rh_ratio=0.675, gravity="subregion",
               integrator="sei", seed=3, checkpoint_every=0.02)
    whole = Simulation(RingConfig(**cfg, orbits=0.04)).run(output=tmp_path / "whole.h5")
    path = tmp_path / "part.h5"
    Simulation(RingConfig(**cfg, orbits=0.02)).run(output=path)
    resumed = Simulation.resume(path).run(orbits=0.04)
    np.testing.assert_array_equal(whole.checkpoint["pos"], resumed.checkpoint["pos"])
    np.testing.assert_array_equal(whole.checkpoint["vel"], resumed.checkpoint["vel"])
