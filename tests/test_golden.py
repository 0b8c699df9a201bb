"""Bit-for-bit regression: short runs of every integrator x gravity solver x collisions on/off,
and the default run's first 0.2 orbit, against hashes recorded before the core was refactored.

The hashes cover every timeseries column and the final snapshot (pos, vel, id) and the
checkpoint's carried gravity (g, jg). They are exact on the CPU they were recorded on (numba
compiles for the host, and fastmath sums may round differently on another instruction set);
elsewhere the test falls back to comparing the recorded sums to 1e-9 relative.

Two flavours of the same code: the float32 direct kernel and the tree, whose compiled entry
points call other compiled (not inlined) functions, rounded in the last bits differently when
compiled in the process and when loaded from numba's on-disk cache (measured: up to 4e-7 of
|a| in float32, 2e-15 in the tree; each flavour is itself reproducible). So ``runs`` holds the
hashes with the kernels from the cache and ``fresh`` those compiled afresh, both recorded from
the code before the refactor; a run must equal one of them bit for bit. (The tree's walk now
loads the compiled flavour from the cache too, kernels/tree_walk.py's ``walk``.)

Regenerate (only when a change is meant to alter results, and say so in the commit):
    RINGBOX_REGEN_GOLDEN=1 python -m pytest tests/test_golden.py
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np
import pytest

from ringbox import RingConfig, Simulation, open_run

GOLDEN = Path(__file__).with_name("golden") / "runs.json"
SMALL = dict(n=200, tau=0.4, epsilon=0.5, rh_ratio=0.82, seed=3)
SMALL_ORBITS = 0.1
# (integrator, gravity, gravity_precision): every solver each integrator accepts
METHODS = [("hermite", "direct", "float64"), ("hermite", "tree", "float64"),
           ("hermite", "none", "float64"), ("sei", "direct", "float64"),
           ("sei", "direct", "float32"), ("sei", "tree", "float64"), ("sei", "none", "float64")]
# SEI with one collision check a step, as when the hashes were recorded (collision_checks = 1;
# the default's checks within a step are tested in test_collision_checks.py and test_resume.py)
CASES = {f"{i}-{g}{'32' if p == 'float32' else ''}-{'coll' if c else 'nocoll'}":
         dict(SMALL, integrator=i, gravity=g, gravity_precision=p, collisions=c,
              collision_checks=1)
         for i, g, p in METHODS for c in (True, False)}
# the ring of the CLI's default run (DEFAULT_RUN in cli.py: Table 3's first row) with the paper's
# method (Hermite, float64 direct), its first 0.2 orbit
CASES["default-run-0.2"] = dict(n=2460, lx=60.0, ly=60.0, epsilon=0.4, rh_ratio=0.675)
ORBITS = {"default-run-0.2": 0.2}
# the timeseries columns when the hashes were recorded: the digest covers these, bit for bit,
# so a column added since (mean_epsilon) does not change it
GOLDEN_COLUMNS = ("t", "vx_rms", "vy_rms", "vz_rms", "dt", "n_collisions", "max_overlap",
                  "n_steps")


def _host_cpu() -> str:
    import llvmlite.binding as llvm

    return llvm.get_host_cpu_name()


def _digest(arrays) -> str:
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(str(a.dtype).encode() + str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _record(path: Path) -> dict:
    run = open_run(path)
    ts = run.timeseries
    last = run.snapshot(-1)
    ck = run.checkpoint
    return {
        "timeseries": _digest([ts[k] for k in sorted(GOLDEN_COLUMNS)]),
        "snapshot": _digest([np.array(last.t), last.pos, last.vel, last.id]),
        "carried": _digest([ck["g"], ck["jg"]]),
        "rows": int(ts.n_rows),
        "sums": [float(np.sum(last.pos)), float(np.sum(np.abs(last.vel))),
                 float(np.sum(ts["vx_rms"])), float(np.sum(np.abs(ck["g"])))],
    }


def _run(name: str, tmp_path: Path) -> dict:
    cfg = RingConfig(**CASES[name])
    out = tmp_path / f"{name}.h5"
    Simulation(cfg).run(orbits=ORBITS.get(name, SMALL_ORBITS), output=out)
    return _record(out)


def _golden() -> dict:
    return json.loads(GOLDEN.read_text()) if GOLDEN.is_file() else {}


@pytest.mark.parametrize("name", sorted(CASES))
def test_bit_for_bit(name, tmp_path):
    got = _run(name, tmp_path)
    if os.environ.get("RINGBOX_REGEN_GOLDEN"):
        data = _golden()
        data.setdefault("cpu", _host_cpu())
        data.setdefault("runs", {})[name] = got  # the "fresh" flavour: regenerate with an
        # empty NUMBA_CACHE_DIR and copy the differing hashes there by hand
        GOLDEN.parent.mkdir(exist_ok=True)
        GOLDEN.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")
        return
    data = _golden()
    want = data["runs"][name]
    assert got["rows"] == want["rows"]
    if data["cpu"] == _host_cpu():
        keys = ("timeseries", "snapshot", "carried")
        hashes = {k: got[k] for k in keys}
        flavours = [{k: want[k] for k in keys}, data.get("fresh", {}).get(name)]
        assert hashes in flavours, f"{name}: {hashes} is neither recorded flavour {flavours}"
    else:  # another instruction set: the same physics to rounding, not the same bits
        np.testing.assert_allclose(got["sums"], want["sums"], rtol=_rounding(name), atol=1e-12)


def _rounding(name: str) -> float:
    """How far the recorded sums may move on another CPU: float64 rounding, or float32's for the
    float32 kernel, whose sums a different vector width adds in a different order (measured on
    znver4 against the rocketlake record: 5.5e-8 of sum |g|, positions within 1e-9)."""
    return 1e-6 if "direct32" in name else 1e-9
