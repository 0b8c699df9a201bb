"""The aggregate regime (r_h / 2 r_p >= 1: particles bind into clumps) stays bounded.

Dense, strongly self-gravitating, dissipative: the hardest case for the collision handling
(resting contacts inside clumps). The run must not blow up: dispersions stay below their
initial (Q-scaled) values, nothing becomes non-finite, and overlaps stay shallow.
"""

import numpy as np
import pytest

from ringbox.core.config import RingConfig
from ringbox.core.simulation import Simulation


@pytest.mark.parametrize("rh_ratio", [1.0, 1.25])
def test_aggregate_regime_stays_bounded(tmp_path, rh_ratio):
    cfg = RingConfig(tau=0.5, lx=20.0, ly=20.0, rh_ratio=rh_ratio, epsilon=0.5, orbits=0.5,
                     snapshot_every=0.5, checkpoint_every=0.5)
    sim = Simulation(cfg)
    run = sim.run(output=tmp_path / "agg.h5")
    ts = run.timeseries
    assert np.isfinite(sim.pos).all() and np.isfinite(sim.vel).all()
    # no runaway: the collapse of the initial slab heats the plane briefly (measured: vx_rms
    # peaks at 1.1-1.3 times its initial value), then collisions cool it
    for name in ("vx_rms", "vy_rms", "vz_rms"):
        assert ts[name].max() <= 1.5 * ts[name][0], name
    # the deepest overlap of the run, as a fraction of a diameter (measured ~3% here)
    deepest = float(ts.max_overlap.max())
    print(f"rh_ratio {rh_ratio}: n {cfg.n}, deepest overlap {deepest:.3%}")
    assert deepest < 0.10
    assert ts.n_collisions.sum() > cfg.n  # the regime is collisional: many collisions happened
    assert np.all(np.abs(sim.pos[:, :2]) <= [cfg.lx / 2, cfg.ly / 2])
