"""The GPU solvers (gravity = "gpu": ``gpu`` and ``gpu32``) against the CPU kernels, through
numba's CUDA simulator.

The simulator must be switched on (NUMBA_ENABLE_CUDASIM=1) before numba.cuda is first
imported, so the GPU half runs in a child process: this file run as a script
(``python tests/test_gpu_gravity.py INPUTS OUTPUTS``) reads the states written here, evaluates
them with the GPU solvers and runs the GPU simulations, and writes the results back; the
references (tests/test_gravity.py's brute force, the CPU kernels, the same runs with gravity =
"direct") are computed here, in the test process, which never imports numba.cuda.

Cases: tests/test_gravity.py's particles (half of them within 1.5 of a face, so pairs meet
across the sheared faces) in four boxes and times (nonzero offsets, one at t = 1234.5678
where the offset is formed in floating point), one of them with more particles than a tile
and a block (two blocks, a partial last tile); a lattice whose separations are exactly half a
box (exact inverses of lx and ly), where the nearest image is a tie that both rules must break
the same way (to even); per-particle masses; the registry's contracts that the shared tests
(test_architecture.py, test_gravity_masses.py, test_stress_gravity.py) can only ask of a
solver where a GPU is found; short SEI and Hermite runs. Bounds: float64 as the CPU kernels'
own tests (1e-12 relative; 1e-10 at the large t), float32 as test_gravity.py's and
test_gravity_masses.py's bounds on the CPU float32 kernel. Where a CUDA toolkit is installed,
a second child compiles the kernels to PTX for a real GPU. The simulator measures nothing
about speed.

On a machine with a GPU, ``RINGBOX_GPU_TESTS=device`` runs the same child without the
simulator (NUMBA_ENABLE_CUDASIM removed from its environment), so every check above holds the
kernels as compiled for that GPU (FMAs, libdevice's rint) to the same bounds; the child then
refuses to run where numba.cuda finds no GPU, so the mode cannot pass on the simulator
unnoticed (benchmarks/gpu_device_check.sh sets it).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent

# (lx, ly, t, n, seed): the states of the field checks
CASES = {
    "paper_box": (31.0, 27.0, 5.3, 40, 1),  # test_gravity's: offset 3.45
    "late": (31.0, 27.0, 1234.5678, 40, 2),  # the offset 57407 reduced in floating point
    "tall": (20.0, 60.0, 2.7, 48, 3),  # offset 81 = 21 (mod 60): a long sheared face
    "two_blocks": (40.0, 36.0, 0.9, 150, 4),  # 150 > TILE: two blocks, last tile of 22
}
LATTICE = (32.0, 16.0, 0.25)  # lx, ly exact powers of 2; offset 1.5 * 32 * 0.25 = 12 exactly
MASSES_CASE = "paper_box"
# the runs: SEI steps (its kick is ``acc``) and Hermite steps (``acc_jerk``) from the same
# initial state as the same run with gravity = "direct"
RUN = {"n": 40, "tau": 0.4, "seed": 7}
SEI_STEPS, HERMITE_STEPS = 30, 8
CHILD_TIMEOUT_S = 600
# where the child runs the kernels: numba's simulator, or with RINGBOX_GPU_TESTS=device the GPU
DEVICE = os.environ.get("RINGBOX_GPU_TESTS") == "device"


def _lattice():
    """4 x 4 particles 8 apart in x, 4 in y: every x separation of 16 is lx / 2, and with the
    offset 12 some y separations are ly / 2, ties of the nearest-image rule."""
    lx, ly, _ = LATTICE
    gx, gy = np.meshgrid(np.arange(-16.0, 16.0, 8.0), np.arange(-8.0, 8.0, 4.0), indexing="ij")
    rng = np.random.default_rng(11)
    pos = np.column_stack([gx.ravel(), gy.ravel(), rng.normal(0.0, 0.7, gx.size)])
    vel = rng.normal(0.0, 0.5, pos.shape)
    vel[:, 1] -= 1.5 * pos[:, 0]
    return pos, vel


# --- the child: the GPU side ---------------------------------------------------------------


def _child(inputs: str, outputs: str) -> None:
    """Evaluate every state of ``inputs`` with the GPU solvers, run the GPU simulations, save
    the results to ``outputs`` (npz; keys as the test process reads them)."""
    from ringbox import RingConfig, Simulation
    from ringbox.core import units
    from ringbox.core.box import ShearingBox
    from ringbox.core.gravity import GRAVITY_SOLVERS

    data = np.load(inputs)
    out = {}
    if DEVICE:
        from numba import config, cuda

        if config.ENABLE_CUDASIM or not cuda.is_available():
            sys.exit("RINGBOX_GPU_TESTS=device, but numba.cuda finds no GPU (or the simulator "
                     "is on)")
        name = cuda.get_current_device().name
        out["device"] = np.array(name.decode() if isinstance(name, bytes) else str(name))

    def solver(cls_name, name, masses=None):
        lx, ly, _ = data[f"{name}/box"]
        cls = GRAVITY_SOLVERS[cls_name]
        cfg = RingConfig(n=len(data[f"{name}/pos"]), lx=float(lx), ly=float(ly),
                         gravity=cls.gravity, gravity_precision=cls.precision,
                         integrator="hermite" if cls.jerk_in_precision else "sei")
        return cls(cfg, ShearingBox(float(lx), float(ly)), masses)

    for name in [*CASES, "lattice"]:
        pos, vel, t = data[f"{name}/pos"], data[f"{name}/vel"], float(data[f"{name}/box"][2])
        variants = [("", None)] + ([("masses/", data["masses"])] if name == MASSES_CASE else [])
        for prefix, masses in variants:
            for cls_name in ("gpu", "gpu32"):
                s = solver(cls_name, name, masses)
                out[f"{prefix}{name}/{cls_name}/acc"] = s.acc(pos, vel, t)
                if cls_name == "gpu":  # gpu32's acc_jerk is this very kernel
                    out[f"{prefix}{name}/gpu/acc_jerk"] = np.stack(s.acc_jerk(pos, vel, t))
    # the registry's contracts (tests/test_architecture.py, test_gravity_masses.py,
    # test_stress_gravity.py hold every solver to them, where a GPU is found)
    name = MASSES_CASE
    pos, vel, t = data[f"{name}/pos"], data[f"{name}/vel"], float(data[f"{name}/box"][2])
    n = len(pos)
    for cls_name in ("gpu", "gpu32"):
        for label, m in (("none", None), ("one", np.full(n, units.MASS)),
                         ("two", np.full(n, 2 * units.MASS))):
            s = solver(cls_name, name, m)
            out[f"contract/{cls_name}/{label}"] = np.stack([*s.acc_jerk(pos, vel, t),
                                                            s.acc(pos, vel, t)])
            if m is None:
                out[f"contract/{cls_name}/stress"] = s.stress(pos, vel, t)
    s = solver("gpu", name)
    g, jg = s.acc_jerk(pos, vel, t)
    changed = np.array(UPDATE_CHANGED, dtype=np.int64)
    old_pos, old_vel = pos[changed].copy(), vel[changed].copy()
    p2, v2 = moved(pos, vel)
    out["contract/update"] = np.stack(s.update(p2, v2, old_pos, old_vel, changed, t, g, jg))
    out["contract/fresh"] = np.stack(s.acc_jerk(p2, v2, t))
    for integrator, steps in (("sei", SEI_STEPS), ("hermite", HERMITE_STEPS)):
        sim = Simulation(RingConfig(**RUN, integrator=integrator, gravity="gpu"))
        for _ in range(steps):
            sim.step(sim.timestep())
        out[f"run/{integrator}"] = np.stack([sim.pos, sim.vel])
        out[f"run/{integrator}/t"] = np.array(sim.t)
    np.savez(outputs, **out)


UPDATE_CHANGED = (3, 17, 30)  # particles that "collided": the update's O(N k) path


def moved(pos, vel):
    """The state after the collisions of UPDATE_CHANGED (test_architecture.py's change)."""
    p2, v2 = pos.copy(), vel.copy()
    p2[list(UPDATE_CHANGED)] += 0.05
    v2[list(UPDATE_CHANGED)] *= -0.5
    return p2, v2


# --- the test process: the references --------------------------------------------------------


def _states():
    from test_gravity import particles

    states = {}
    for name, (lx, ly, t, n, seed) in CASES.items():
        pos, vel = particles(n, seed=seed, lx=lx, ly=ly)
        states[name] = (pos, vel, lx, ly, t)
    states["lattice"] = (*_lattice(), *LATTICE)
    return states


@pytest.fixture(scope="module")
def gpu(tmp_path_factory):
    """(the states, the child's results): one child for the whole file (the simulator's start
    and every GPU evaluation)."""
    from test_gravity_masses import lognormal_masses

    tmp = tmp_path_factory.mktemp("gpu")
    states = _states()
    arrays = {"masses": lognormal_masses(CASES[MASSES_CASE][3], seed=5)}
    for name, (pos, vel, lx, ly, t) in states.items():
        arrays.update({f"{name}/pos": pos, f"{name}/vel": vel, f"{name}/box": [lx, ly, t]})
    np.savez(tmp / "in.npz", **arrays)
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_ENABLE_CUDASIM"}
    if not DEVICE:
        env["NUMBA_ENABLE_CUDASIM"] = "1"
    proc = subprocess.run([sys.executable, __file__, str(tmp / "in.npz"), str(tmp / "out.npz")],
                          env=env, capture_output=True, text=True, timeout=CHILD_TIMEOUT_S,
                          cwd=HERE)
    assert proc.returncode == 0, proc.stderr[-4000:]
    with np.load(tmp / "out.npz") as f:
        results = dict(f)
    return states, arrays["masses"], results


@pytest.mark.skipif(not DEVICE, reason="RINGBOX_GPU_TESTS=device runs the child on a GPU")
def test_device_mode_ran_on_a_gpu(gpu):
    """With RINGBOX_GPU_TESTS=device the fields above came from a real GPU, named here."""
    _, _, res = gpu
    print(f"GPU checks ran on: {res['device']}")
    assert str(res["device"])


def _errors(a, b):
    """Per-particle |a_i - b_i| / |b_i|."""
    return np.linalg.norm(a - b, axis=1) / np.linalg.norm(b, axis=1)


def _cpu(pos, vel, lx, ly, t, masses=None):
    """(acc, jerk) of gravity_direct, acc of gravity_direct_acc and gravity_direct_acc32, with
    the solver's gm (bind_masses), as the direct solvers call them."""
    from ringbox.core.box import ShearingBox
    from ringbox.core.gravity.base import bind_masses
    from ringbox.core.kernels.gravity import (
        gravity_direct,
        gravity_direct_acc,
        gravity_direct_acc32,
    )

    gm, w = bind_masses(masses, len(pos))
    args = ShearingBox(lx, ly).kernel_args(t)
    acc, jerk, acc64, acc32 = (np.full_like(pos, np.nan) for _ in range(4))
    gravity_direct(pos, vel, *args, gm, acc, jerk, *w)
    gravity_direct_acc(pos, *args, gm, acc64, *w)
    gravity_direct_acc32(pos, *args, gm, acc32, *w)
    return acc, jerk, acc64, acc32


@pytest.mark.parametrize("name", [*CASES, "lattice"])
def test_float64_fields_are_the_cpu_direct_sums(gpu, name):
    """acc and jerk (acc_jerk) and acc alone, float64 on the GPU: the CPU kernels' to
    rounding; and test_gravity.py's brute force to its bounds (1e-12; 1e-10 at the large t,
    its docstring says why), except on the lattice, whose ties the brute force's half-open
    window breaks otherwise than the kernels' rule."""
    from test_gravity import brute_force

    from ringbox.core import units

    states, _, res = gpu
    pos, vel, lx, ly, t = states[name]
    acc, jerk, acc64, _ = _cpu(pos, vel, lx, ly, t)
    g_acc, g_jerk = res[f"{name}/gpu/acc_jerk"]
    assert _errors(g_acc, acc).max() < 1e-12 and _errors(g_jerk, jerk).max() < 1e-12
    assert _errors(res[f"{name}/gpu/acc"], acc64).max() < 1e-12
    if name != "lattice":
        tol = 1e-10 if t > 1000 else 1e-12
        acc_bf, jerk_bf = brute_force(pos, vel, lx, ly, t, gm=units.G * units.MASS)
        assert _errors(g_acc, acc_bf).max() < tol and _errors(g_jerk, jerk_bf).max() < tol


@pytest.mark.parametrize("name", [*CASES, "lattice"])
def test_float32_acceleration_within_the_float32_bound(gpu, name):
    """gpu32's acc: within test_gravity.py's bound on gravity_direct_acc32 of the float64 sum
    (worst particle 3e-4; median float32-sized, below 1e-5, yet not float64-sized, above 1e-9:
    the pair arithmetic really is single precision), and as close to the CPU float32 kernel
    (which rounds the same positions, and sums each pair once in another order)."""
    states, _, res = gpu
    pos, vel, lx, ly, t = states[name]
    acc, _, _, acc32 = _cpu(pos, vel, lx, ly, t)
    g32 = res[f"{name}/gpu32/acc"]
    for ref in (acc, acc32):
        err = _errors(g32, ref)
        assert err.max() < 3e-4 and np.median(err) < 1e-5
    assert np.median(_errors(g32, acc)) > 1e-9
    # gpu32's acc_jerk is the float64 one (jerk_in_precision False): not checked twice here


def test_masses(gpu):
    """Per-particle masses (lognormal, a factor 100): the weighted kernels against the CPU's
    with the same masses, float64 to rounding, float32 to test_gravity_masses.py's bounds; and
    the masses matter (their mean is far off)."""
    from test_gravity_masses import F32_MAX, F32_MEDIAN, F32_P99

    states, masses, res = gpu
    pos, vel, lx, ly, t = states[MASSES_CASE]
    acc, jerk, acc64, acc32 = _cpu(pos, vel, lx, ly, t, masses)
    g_acc, g_jerk = res[f"masses/{MASSES_CASE}/gpu/acc_jerk"]
    assert _errors(g_acc, acc).max() < 1e-12 and _errors(g_jerk, jerk).max() < 1e-12
    assert _errors(res[f"masses/{MASSES_CASE}/gpu/acc"], acc64).max() < 1e-12
    g32 = res[f"masses/{MASSES_CASE}/gpu32/acc"]
    err = _errors(g32, acc)
    assert np.median(err) < F32_MEDIAN and np.percentile(err, 99) < F32_P99
    assert err.max() < F32_MAX and np.median(err) > 1e-9
    assert _errors(g32, acc32).max() < F32_MAX
    mean = _cpu(pos, vel, lx, ly, t, np.full(len(pos), masses.mean()))[0]
    assert np.median(_errors(mean, acc)) > 0.1


@pytest.mark.parametrize(("integrator", "steps"), [("sei", SEI_STEPS),
                                                   ("hermite", HERMITE_STEPS)])
def test_runs_match_the_direct_solvers(gpu, integrator, steps):
    """The same run with gravity = "gpu" and "direct": SEI (kicked by ``acc``) and Hermite
    (``acc_jerk``, its step criterion too) end at the same time, in the same state to a few
    ulps of the box (the sums differ by rounding; the runs are short enough that it does not
    grow)."""
    from ringbox import RingConfig, Simulation

    _, _, res = gpu
    sim = Simulation(RingConfig(**RUN, integrator=integrator, gravity="direct"))
    for _ in range(steps):
        sim.step(sim.timestep())
    pos, vel = res[f"run/{integrator}"]
    assert float(res[f"run/{integrator}/t"]) == pytest.approx(sim.t, rel=1e-12)
    np.testing.assert_allclose(pos, sim.pos, rtol=0, atol=1e-11 * sim.config.lx)
    np.testing.assert_allclose(vel, sim.vel, rtol=0, atol=1e-11)


def test_registry_contracts(gpu):
    """What tests/test_architecture.py, test_gravity_masses.py and test_stress_gravity.py ask
    of every registered solver, here for gpu and gpu32: an array of equal masses is the
    uniform path bit for bit (MASS: the same fields; 2 MASS: exactly twice); the stress is the
    CPU direct solver's (the same float64 sum); the update after collisions equals a fresh
    evaluation (rtol 1e-9, as there), and that fresh evaluation is the CPU's at the new state."""
    from ringbox import RingConfig
    from ringbox.core.box import ShearingBox
    from ringbox.core.gravity import GRAVITY_SOLVERS

    states, _, res = gpu
    pos, vel, lx, ly, t = states[MASSES_CASE]
    for cls_name in ("gpu", "gpu32"):
        none, one, two = (res[f"contract/{cls_name}/{m}"] for m in ("none", "one", "two"))
        assert np.array_equal(one, none) and np.array_equal(two, 2 * none)
    cfg = RingConfig(n=len(pos), lx=lx, ly=ly, gravity="direct")
    ref = GRAVITY_SOLVERS["direct"](cfg, ShearingBox(lx, ly)).stress(pos, vel, t)
    for cls_name in ("gpu", "gpu32"):
        assert np.array_equal(res[f"contract/{cls_name}/stress"], ref)
    g1, jg1 = res["contract/update"]
    fresh_g, fresh_jg = res["contract/fresh"]
    np.testing.assert_allclose(g1, fresh_g, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(jg1, fresh_jg, rtol=1e-9, atol=1e-12)
    acc, jerk, _, _ = _cpu(*moved(pos, vel), lx, ly, t)
    assert _errors(fresh_g, acc).max() < 1e-12 and _errors(fresh_jg, jerk).max() < 1e-12


# --- without a GPU ---------------------------------------------------------------------------


def test_without_cuda_the_config_is_valid_and_the_solver_refuses(monkeypatch):
    """RingConfig(gravity="gpu") is a valid config wherever it is made (float64 with SEI or
    Hermite, float32 with SEI; float32 with Hermite refused as for direct); building the solver
    where numba.cuda finds no GPU, or where numba has no CUDA target, raises ConfigError saying
    what is missing and what to use instead. numba.cuda is faked here, never imported."""
    from ringbox import RingConfig, Simulation
    from ringbox.core.config import ConfigError
    from ringbox.core.kernels import gpu_gravity

    for precision, integrator in (("float64", "sei"), ("float64", "hermite"),
                                  ("float32", "sei")):
        RingConfig(n=30, gravity="gpu", gravity_precision=precision, integrator=integrator)
    with pytest.raises(ConfigError, match="float32 is implemented for"):
        RingConfig(n=30, gravity="gpu", gravity_precision="float32", integrator="hermite")

    class NoGpu:
        @staticmethod
        def is_available():
            return False

    monkeypatch.setattr(gpu_gravity, "cuda_module", lambda: NoGpu)
    for precision in ("float64", "float32"):
        cfg = RingConfig(n=30, gravity="gpu", gravity_precision=precision, integrator="sei")
        with pytest.raises(ConfigError) as e:
            Simulation(cfg)
        assert str(e.value) == ("gravity = 'gpu' needs a CUDA GPU and driver "
                                "(numba.cuda.is_available() is False); use gravity = 'direct' "
                                "or 'tree'.")

    def no_target():
        raise ImportError("No module named 'numba.cuda'")

    monkeypatch.setattr(gpu_gravity, "cuda_module", no_target)
    with pytest.raises(ConfigError, match=r"numba's CUDA target.*ringbox\[gpu\]"):
        Simulation(RingConfig(n=30, gravity="gpu", integrator="sei"))
    assert not gpu_gravity.cuda_available()


def test_without_the_simulator_no_gpu_is_found_here():
    """A child without NUMBA_ENABLE_CUDASIM: importing ringbox and making the config import
    no numba.cuda; the solver then asks numba.cuda, and unless this machine has a GPU the
    run is refused with the message above (with RINGBOX_GPU_TESTS=device it must run)."""
    code = ("import sys\n"
            "from ringbox import RingConfig, Simulation\n"
            "from ringbox.core.config import ConfigError\n"
            "cfg = RingConfig(n=30, gravity='gpu', integrator='sei')\n"
            "assert 'numba.cuda' not in sys.modules\n"
            "try:\n"
            "    Simulation(cfg)\n"
            "except ConfigError as e:\n"
            "    print('refused:', e)\n"
            "else:\n"
            "    from numba import cuda\n"
            "    print('gpu' if cuda.is_available() else 'ran without a GPU')\n")
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_ENABLE_CUDASIM"}
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                          text=True, timeout=CHILD_TIMEOUT_S)
    assert proc.returncode == 0, proc.stderr[-4000:]
    out = proc.stdout.strip()
    refused = ("refused: gravity = 'gpu' needs a CUDA GPU and driver "
               "(numba.cuda.is_available() is False); use gravity = 'direct' or 'tree'.")
    assert out == "gpu" or (not DEVICE and out == refused)


# --- the device code, compiled for a real GPU -------------------------------------------------


def _ptx_child() -> None:
    """Compile every kernel to PTX for a real GPU (no simulator, no driver: the compute
    capability is given, numba's NVVM does the rest) and print, per kernel, the float64
    arithmetic instructions and the barriers; "no nvvm" where numba finds no CUDA toolkit."""
    import re
    from types import SimpleNamespace

    from numba import cuda, float32, float64
    from numba.cuda import dispatcher
    from numba.cuda.cudadrv import nvvm

    if not nvvm.is_available():
        print("no nvvm")
        return
    cc = max(nvvm.get_supported_ccs())
    # device functions are compiled for the current device's capability: there is none here
    dispatcher.get_current_device = lambda: SimpleNamespace(compute_capability=cc)
    from ringbox.core.kernels.gpu_gravity import kernels

    a2 = float64[:, ::1]
    box64, box32 = (float64,) * 5, (float32,) * 5
    sigs = {"acc_jerk64": (a2, a2, float64[::1], *box64, float64, a2, a2),
            "acc64": (a2, float64[::1], *box64, float64, a2),
            "acc32": (a2, float32[::1], *box32, float64, a2)}
    for name, sig in sigs.items():
        for weighted, kernel in enumerate(getattr(kernels(), name)):
            ptx = cuda.compile_ptx(kernel.py_func, sig, cc=cc)[0]
            f64 = sorted(set(re.findall(r"\b((?:add|sub|mul|fma|div|rcp|sqrt)[.\w]*\.f64)\b",
                                        ptx)))
            print(name, weighted, len(re.findall(r"\bbar\.sync", ptx)),
                  len(re.findall(r"\bcvt\.rni\.", ptx)), " ".join(f64) or "-")


def test_kernels_compile_for_a_gpu():
    """Where numba finds NVVM (a CUDA toolkit, no GPU needed), every kernel compiles to PTX;
    each has its tile's two barriers and the round-to-nearest-even instruction of the
    nearest-image rule; the float32 kernel does no float64 arithmetic but the final gm
    multiply, the float64 ones use the correctly rounded square root and reciprocal (no
    fast-math approximations)."""
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_ENABLE_CUDASIM"}
    proc = subprocess.run([sys.executable, __file__, "--ptx"], env=env, capture_output=True,
                          text=True, timeout=CHILD_TIMEOUT_S, cwd=HERE)
    assert proc.returncode == 0, proc.stderr[-4000:]
    lines = proc.stdout.strip().splitlines()
    if lines == ["no nvvm"]:
        pytest.skip("numba finds no NVVM (CUDA toolkit) to compile the kernels with")
    rows = {tuple(line.split()[:2]): line.split()[2:] for line in lines}
    assert len(rows) == 6
    for (name, _weighted), (barriers, rni, *f64) in rows.items():
        assert barriers == "2" and int(rni) >= 2, (name, barriers, rni)
        if name == "acc32":
            assert f64 == ["mul.f64"], f64
        else:
            assert "sqrt.rn.f64" in f64 and "rcp.rn.f64" in f64, f64
            assert not any(op.startswith(("sqrt.approx", "rcp.approx")) for op in f64)


if __name__ == "__main__":
    if sys.argv[1:] == ["--ptx"]:
        _ptx_child()
    else:
        _child(*sys.argv[1:3])
