"""Initial conditions: no overlaps (periodic in x, y), bounds, velocities, determinism."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from ringbox.core import units
from ringbox.core.config import ConfigError, RingConfig
from ringbox.core.initial import initial_conditions


def overlapping_pairs(pos, cfg):
    """Pairs closer than 2 r_p, nearest image in x and y, z open."""
    h = cfg.slab_thickness * cfg.r_p
    shifted = pos + [cfg.lx / 2, cfg.ly / 2, h]
    box = [cfg.lx, cfg.ly, 4 * h]  # z never wraps: 4 h exceeds any z distance by > 2 r_p
    shifted[:, :2] %= box[:2]
    shifted[:, :2][shifted[:, :2] >= box[:2]] = 0.0  # % can round up to the box length
    return cKDTree(shifted, boxsize=box).query_pairs(2 * cfg.r_p)


def check(cfg):
    pos, vel, _, rng = initial_conditions(cfg)
    assert pos.shape == vel.shape == (cfg.n, 3)
    for a in (pos, vel):
        assert a.dtype == np.float64 and a.flags["C_CONTIGUOUS"]
    assert np.all((-cfg.lx / 2 <= pos[:, 0]) & (pos[:, 0] < cfg.lx / 2))
    assert np.all((-cfg.ly / 2 <= pos[:, 1]) & (pos[:, 1] < cfg.ly / 2))
    assert np.all(np.abs(pos[:, 2]) < cfg.slab_thickness * cfg.r_p / 2)
    assert not overlapping_pairs(pos, cfg)
    return pos, vel, rng


def peculiar(pos, vel):
    v = vel.copy()
    v[:, 1] += 1.5 * pos[:, 0]
    return v


def q_of(pos, vel, cfg):
    """Toomre Q (Eq. 1, Omega = G = 1) from the rms of the peculiar vx about zero."""
    vx = peculiar(pos, vel)[:, 0]
    return np.sqrt(np.mean(vx**2)) / (3.36 * cfg.n * 1.5 / (cfg.lx * cfg.ly))


def test_paper_largest_run_packs():
    # Table 3's largest run: 42,780 particles, 240 x 260 r_h, rh_ratio 0.675 (tau ~ 1.2).
    cfg = RingConfig(n=42780, lx=240, ly=260, rh_ratio=0.675, epsilon=0.4)
    pos, vel, _ = check(cfg)
    q = q_of(pos, vel, cfg)
    assert q == pytest.approx(cfg.q_init_min, rel=1e-12)  # uniform [-5, 5] alone gives Q ~ 0.8


@pytest.mark.parametrize("tau", [1.5, 2.0])
def test_dense_cases_pack_in_the_default_slab(tau):
    check(RingConfig(tau=tau, rh_ratio=0.675, lx=60, ly=60))


def test_near_the_filling_limit():
    check(RingConfig(tau=1.0, rh_ratio=0.82, lx=30, ly=30, slab_thickness=6.0, max_filling=0.25))


def test_velocities_uniform_when_q_is_already_high():
    # tau 0.1: Q of uniform [-5, 5] is ~ 2.9 / (3.36 * 0.13) > 2, so nothing is scaled.
    cfg = RingConfig(tau=0.1)
    pos, vel, _ = check(cfg)
    v = peculiar(pos, vel)
    assert np.abs(v).max() <= cfg.v_init
    assert np.abs(v).max() > 0.99 * cfg.v_init
    assert q_of(pos, vel, cfg) >= cfg.q_init_min


def test_velocities_scaled_to_q_init_min():
    cfg = RingConfig(tau=0.4, q_init_min=3.0)
    pos, vel, _ = check(cfg)
    assert q_of(pos, vel, cfg) == pytest.approx(3.0, rel=1e-12)
    v = peculiar(pos, vel)
    # One common factor: the components stay uniform over a symmetric interval.
    assert np.abs(v).max(axis=0) == pytest.approx([np.abs(v).max()] * 3, rel=0.01)


def test_shear_is_included():
    cfg = RingConfig(tau=0.2, v_init=0.0, q_init_min=0.0)
    pos, vel, _ = check(cfg)
    np.testing.assert_array_equal(vel[:, 0], 0.0)
    np.testing.assert_allclose(vel[:, 1], -units.SHEAR * pos[:, 0], rtol=0, atol=0)


def test_deterministic_for_a_seed():
    cfg = RingConfig(tau=0.8, lx=40, ly=40)
    p1, v1, _, r1 = initial_conditions(cfg)
    p2, v2, _, r2 = initial_conditions(cfg)
    assert p1.tobytes() == p2.tobytes() and v1.tobytes() == v2.tobytes()
    assert r1.bit_generator.state == r2.bit_generator.state
    fresh = np.random.Generator(np.random.PCG64(cfg.seed)).bit_generator.state
    assert r1.bit_generator.state != fresh  # returned after use
    p3, v3, _, _ = initial_conditions(cfg.replace(seed=2))
    assert not np.array_equal(p1, p3) and not np.array_equal(v1, v3)


def test_impossible_packing_raises():
    # Random sequential addition jams near a filling factor of 0.38, below this one.
    cfg = RingConfig(tau=3.0, rh_ratio=0.675, lx=20, ly=20, slab_thickness=8.2, max_filling=0.49)
    with pytest.raises(ConfigError, match="Could not place"):
        initial_conditions(cfg)
