"""validation/rebound_rings_peer.py: REBOUND's Saturn's-rings example as the issue 12 peer.

Skipped without rebound or gcc. One 0.05-orbit run (a separate process, as the script is used)
is shared by the output checks; the rest run in the process and take no steps.
"""

from __future__ import annotations

import ctypes
import importlib.util
import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rebound")
if shutil.which("gcc") is None:
    pytest.skip("the peer compiles its restitution law with gcc", allow_module_level=True)

from ringbox.core.config import ConfigError  # noqa: E402

SCRIPT = Path(__file__).resolve().parent.parent / "validation" / "rebound_rings_peer.py"

# problem.c's setup, typed here rather than read from the module
SIGMA = 400.0  # kg/m^2
RHO = 400.0  # kg/m^3
LX = LY = 2 * 100.0  # m: 2 x 2 root boxes of 100 m
OMEGA = 0.00013143527  # 1/s
DT = 1e-3 * 2 * math.pi / OMEGA  # s
INT_MAX = 2147483647  # REBOUND's REB_RAND_MAX on Linux (tools.c)

QUICK_ORBITS, QUICK_SAMPLE = 0.05, 0.025  # 50 steps, sampled at 0, 25 and 50


def _load():
    spec = importlib.util.spec_from_file_location("rebound_rings_peer", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


peer = _load()


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("peer") / "peer.json"
    subprocess.run([sys.executable, str(SCRIPT), "--orbits", str(QUICK_ORBITS), "--sample-every",
                    str(QUICK_SAMPLE), "--seed", "3", "--out", str(out)], check=True, timeout=120)
    return json.loads(out.read_text())


def test_mass_fills_the_surface_density_and_stops(quick):
    mass = np.array(quick["mass"])
    target = SIGMA * LX * LY  # the loop of problem.c:73 runs while the mass is below this
    assert mass.sum() >= target
    assert mass.sum() - mass[-1] < target  # the last particle added is the one that crossed it
    n = len(mass)
    assert quick["setup"]["N"] == n == len(quick["radius"])
    assert quick["N"] == [n] * len(quick["t"])


def test_radii_and_masses(quick):
    r = np.array(quick["radius"])
    assert r.min() >= 1.0 and r.max() <= 4.0
    np.testing.assert_allclose(quick["mass"], RHO * 4.0 / 3.0 * np.pi * r**3, rtol=1e-14)
    # dN/dr ~ r^-3 on [1, 4]: <r> = int r^-2 / int r^-3 = (1 - 1/4) / ((1 - 1/16) / 2) = 1.6,
    # <r^2> = ln 4 / ((1 - 1/16) / 2); within 5 standard errors
    norm = (1 - 1 / 16) / 2
    mean, second = (1 - 1 / 4) / norm, math.log(4) / norm
    err = math.sqrt((second - mean**2) / len(r))
    assert abs(r.mean() - mean) < 5 * err


def test_initial_state_is_problem_c(quick):
    # vx = vz = 0 and vy = -1.5 OMEGA x: no peculiar velocity; z ~ normal with sigma 1 m, whose
    # rms over N has a standard error of about 1 / sqrt(2 N)
    assert quick["vx_rms"][0] == 0.0 and quick["vz_rms"][0] == 0.0
    assert quick["vy_rms"][0] < 1e-15 and quick["vy_rms_m"][0] < 1e-15
    n = len(quick["mass"])
    assert abs(quick["z_rms"][0] - 1.0) < 5 / math.sqrt(2 * n)


def test_samples_times_and_collisions(quick):
    steps = round(QUICK_SAMPLE / 1e-3)
    np.testing.assert_allclose(quick["t"], [k * steps * DT for k in range(3)], rtol=1e-12)
    c = quick["collisions"]
    assert len(c) == len(quick["t"]) and c[0] == 0
    assert all(isinstance(k, int) and k >= 0 for k in c)
    # the counter in the C law and REBOUND's own log (same function, src/collision.c) agree
    assert c == quick["collisions_log"]
    # randomly placed spheres at optical depth ~0.35 overlap: the start has collisions
    assert sum(c) > 0
    for key in ("vx_rms", "vy_rms", "vz_rms", "vx_rms_m", "vy_rms_m", "vz_rms_m", "z_rms",
                "z_rms_m", "wall"):
        assert len(quick[key]) == len(quick["t"])
    assert quick["wall_s"] == quick["wall"][-1] > 0
    assert quick["setup"]["units"].startswith("SI")


@pytest.mark.parametrize("v", [0.0, 1e-6, 1e-4, 1e-3, 0.01, -0.01, 0.1, 2.0])
def test_bridges_c_against_the_formula(v):
    cor = peer.compile_restitution()
    # Bridges et al. (problem.c:99-101): 0.32 (|v| / 1 cm/s)^-0.234, clipped to [0, 1]
    speed = abs(v) * 100.0
    expected = 1.0 if speed == 0 else min(1.0, 0.32 * speed**-0.234)
    before = cor.calls()
    assert cor.bridges(v) == pytest.approx(expected, rel=1e-14)
    assert cor.calls() == before + 1


def test_bridges_c_at_hand_values():
    cor = peer.compile_restitution()
    assert cor.bridges(0.01) == pytest.approx(0.32, rel=1e-15)  # 1 cm/s: the law's scale
    # 1 mm/s: 0.32 * 0.1^-0.234 = 0.32 * 10^0.234 = 0.5486...
    assert cor.bridges(1e-3) == pytest.approx(0.32 * 10**0.234, rel=1e-14)
    assert cor.bridges(1e-6) == 1.0  # 0.32 * 1e-4^-0.234 = 2.8 clipped


def test_constant_c_law_counts():
    cor = peer.compile_restitution()
    cor.set_epsilon(0.3)
    before = cor.calls()
    assert [cor.constant(v) for v in (0.0, 0.01, -5.0)] == [0.3, 0.3, 0.3]
    assert cor.calls() == before + 3


def test_constant_law_runs_and_counts_what_rebound_logs():
    out = peer.run(law="constant", epsilon=0.5, seed=4, orbits=0.004, sample_every=0.002)
    assert out["setup"]["law"] == "constant" and out["setup"]["epsilon"] == 0.5
    assert out["collisions"] == out["collisions_log"] and sum(out["collisions"]) > 0
    assert out["steps"] == 4 and len(out["t"]) == 3


def _rand_r(seed: int):
    """glibc's rand_r as REBOUND's generator uses it; None where the C library lacks it."""
    try:
        fn = ctypes.CDLL(None).rand_r
    except AttributeError:
        return None
    fn.restype = ctypes.c_int
    state = ctypes.c_uint(seed)
    return lambda: fn(ctypes.byref(state)) / INT_MAX


def test_initial_conditions_are_rebounds_draws_in_problem_c_order():
    """The first particles rebuilt from rand_r by hand: tools.c's uniform, polar normal (variance
    1) and power law, drawn x, y, z, r as problem.c:75-84 does."""
    seed = 12345
    u = _rand_r(seed)
    if u is None:
        pytest.skip("no rand_r in this C library")
    sim, _, _ = peer.build("bridges", 0.5, seed)
    n = sim.N
    xyz, v, r = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros(n)
    sim.serialize_particle_data(xyz=xyz, vxvyvz=v, r=r)
    for i in range(5):
        x = u() * LX - LX / 2
        y = u() * LY - LY / 2
        rsq = 1.0
        while rsq >= 1.0 or rsq < 1e-12:
            v1, v2 = 2 * u() - 1, 2 * u() - 1
            rsq = v1 * v1 + v2 * v2
        z = v1 * math.sqrt(-2 * math.log(rsq) / rsq * 1.0)
        lo, hi = 1.0 ** (-3 + 1), 4.0 ** (-3 + 1)  # power law slope -3 between 1 and 4
        radius = ((hi - lo) * u() + lo) ** (1 / (-3 + 1))
        np.testing.assert_allclose(xyz[i], [x, y, z], rtol=1e-13, atol=1e-13)
        assert r[i] == pytest.approx(radius, rel=1e-13)
        assert v[i] == pytest.approx([0.0, -1.5 * x * OMEGA, 0.0], rel=1e-13, abs=1e-18)


def test_seed_decides_the_particles():
    def radii(seed):
        sim, _, _ = peer.build("constant", 0.5, seed)
        r = np.zeros(sim.N)
        sim.serialize_particle_data(r=r)
        return r

    a, b, c = radii(7), radii(7), radii(8)
    np.testing.assert_array_equal(a, b)
    assert len(a) != len(c) or not np.array_equal(a, c)


class _Stub:
    """serialize_particle_data of two particles, for the weighted moments."""

    def __init__(self, xyz, v, m):
        self.data = dict(xyz=np.array(xyz, float), vxvyvz=np.array(v, float), m=np.array(m, float))

    def serialize_particle_data(self, **arrays):
        for key, arr in arrays.items():
            arr[...] = self.data[key]


def test_number_and_mass_weighted_moments_by_hand():
    # particle 1: m 1, x 10 m, vy = -1.5 OMEGA x + 0.3 (peculiar vy 0.3), vx 0.1, z 2
    # particle 2: m 3, x 0, vy = 0 (peculiar 0), vx -0.2, vz 0.4, z -1
    stub = _Stub([[10.0, 0.0, 2.0], [0.0, 5.0, -1.0]],
                 [[0.1, -1.5 * OMEGA * 10.0 + 0.3, 0.0], [-0.2, 0.0, 0.4]], [1.0, 3.0])
    got = peer._moments(stub, 2)
    assert got["vx_rms"] == pytest.approx(math.sqrt((0.01 + 0.04) / 2))
    assert got["vy_rms"] == pytest.approx(math.sqrt(0.09 / 2))
    assert got["vz_rms"] == pytest.approx(math.sqrt(0.16 / 2))
    assert got["vx_rms_m"] == pytest.approx(math.sqrt((1 * 0.01 + 3 * 0.04) / 4))
    assert got["vy_rms_m"] == pytest.approx(math.sqrt(1 * 0.09 / 4))
    assert got["vz_rms_m"] == pytest.approx(math.sqrt(3 * 0.16 / 4))
    assert got["z_rms"] == pytest.approx(math.sqrt((4 + 1) / 2))
    assert got["z_rms_m"] == pytest.approx(math.sqrt((1 * 4 + 3 * 1) / 4))
    assert got["z_mean_m"] == pytest.approx((1 * 2 - 3 * 1) / 4)


@pytest.mark.parametrize("kwargs", [dict(law="constant", epsilon=1.5),
                                    dict(law="powerlaw"), dict(seed=-1),
                                    dict(sample_every=0.0005), dict(orbits=0.0)])
def test_bad_inputs_are_config_errors(kwargs):
    with pytest.raises(ConfigError):
        peer.run(**kwargs)


def test_cli_error_is_one_line_and_status_2():
    res = subprocess.run([sys.executable, str(SCRIPT), "--orbits", "0.0015"],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 2
    assert res.stderr.count("\n") == 1 and "orbits" in res.stderr
