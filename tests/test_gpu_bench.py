"""The GPU methods in ``ringbox bench`` and the device check's scripts, on a machine without a
GPU: bench leaves gpu and gpu32 out and says so, benchmarks/gpu_kernel_timing.py says there is
nothing to time and exits 0, benchmarks/gpu_device_check.sh parses. What they measure on a GPU
only a GPU can say (docs/guide/gpu.md, "Measuring it on a GPU")."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numba
import pytest
from click.testing import CliRunner

from ringbox.cli import cli
from ringbox.core.gravity.gpu import GpuGravity
from ringbox.tools import bench

ROOT = Path(__file__).resolve().parents[1]
NOT_MEASURED = "gpu, gpu32: not measured, no CUDA GPU (numba.cuda finds none)"


@pytest.fixture
def no_gpu(monkeypatch):
    """This machine as one without a GPU: where numba.cuda finds one, it is hidden."""
    if GpuGravity.available():
        monkeypatch.setattr(GpuGravity, "available", classmethod(lambda cls: False))


def test_the_gpu_methods_are_in_the_table_of_methods():
    """gpu (SEI and Hermite) and gpu32 (SEI only, as direct32) are COMBOS entries, labelled
    as their rows are."""
    assert {("hermite", "gpu"), ("sei", "gpu"), ("sei", "gpu32")} <= set(bench.COMBOS)
    assert bench.method_inputs("sei", "gpu32") == dict(integrator="sei", gravity="gpu",
                                                       gravity_precision="float32", far_every=1)
    _, cfg = bench.case_config(60, **bench.method_inputs("sei", "gpu32"))
    assert bench.method_label(cfg) == "gpu32"


def test_without_a_gpu_bench_says_the_gpu_methods_were_not_measured(tmp_path, monkeypatch,
                                                                     no_gpu):
    """The CLI path: no gpu row, no error, one note in the table's output and in the JSON."""
    monkeypatch.setattr(bench, "COMBOS", (("sei", "tree"), ("hermite", "gpu"), ("sei", "gpu"),
                                          ("sei", "gpu32")))
    out_json = tmp_path / "b.json"
    r = CliRunner().invoke(cli, ["bench", "--quick", "--n", "60", "--steps", "1",
                                 "--no-rebound", "--json", str(out_json)],
                           catch_exceptions=False)
    assert r.exit_code == 0, r.output
    assert f"Note: {NOT_MEASURED}" in r.output
    data = json.loads(out_json.read_text())
    assert [(x["integrator"], x["gravity"]) for x in data["rows"]] == [("sei", "tree")]
    assert NOT_MEASURED in data["notes"]


def test_measurable_keeps_the_gpu_methods_only_on_a_gpu(monkeypatch):
    """Without a GPU, and under numba's simulator (whose times are Python's), the gpu methods
    are left out with a note saying why; on a GPU they stay, with a note naming it; a table
    without them gets no note."""
    cpu = (("sei", "tree"), ("sei", "direct32"))
    combos = cpu + (("hermite", "gpu"), ("sei", "gpu"), ("sei", "gpu32"))
    assert bench.measurable(cpu) == (cpu, [])
    monkeypatch.setattr(GpuGravity, "available", classmethod(lambda cls: False))
    assert bench.measurable(combos) == (cpu, [NOT_MEASURED])
    monkeypatch.setattr(GpuGravity, "available", classmethod(lambda cls: True))
    monkeypatch.setattr(numba.config, "ENABLE_CUDASIM", 1)
    kept, (note,) = bench.measurable(combos)
    assert kept == cpu and "simulator" in note and note.startswith("gpu, gpu32: not measured")
    monkeypatch.setattr(numba.config, "ENABLE_CUDASIM", 0)
    monkeypatch.setattr(bench, "gpu_name", lambda: "Some GPU")
    kept, (note,) = bench.measurable(combos)
    assert kept == combos and note.startswith("gpu, gpu32: on the GPU Some GPU")


def test_the_kernel_table_skips_n_beyond_the_direct_limit(monkeypatch, no_gpu):
    """The kernel table is the CPU direct sum: above DIRECT_MAX_PAIRS it is skipped, said in one
    line, as the scaling table skips its direct rows (bench --n 1000000 must not take hours)."""
    monkeypatch.setattr(bench, "DIRECT_MAX_PAIRS", 100.0)
    monkeypatch.setattr(bench, "COMBOS", (("sei", "tree"),))
    lines = []
    result = bench.main(quick=True, ns=[60], steps=1, rebound=False, echo=lines.append)
    assert result["kernel"] == [] and "Kernel: N 60 skipped" in "\n".join(lines)
    assert [r["gravity"] for r in result["rows"]] == ["tree"]


def _kernel_timing(env):
    return subprocess.run([sys.executable, str(ROOT / "benchmarks" / "gpu_kernel_timing.py")],
                          env=env, capture_output=True, text=True, timeout=120, cwd=ROOT)


def test_gpu_kernel_timing_without_a_gpu_says_so_and_exits_0():
    """Without a GPU (and under the simulator, anywhere) the script times nothing, says why in
    one line, and exits 0."""
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_ENABLE_CUDASIM"}
    runs = [(dict(env, NUMBA_ENABLE_CUDASIM="1"), "simulator")]
    if not GpuGravity.available():
        runs.append((env, "no CUDA GPU"))
    for run_env, why in runs:
        proc = _kernel_timing(run_env)
        assert proc.returncode == 0, proc.stderr[-4000:]
        (line,) = proc.stdout.strip().splitlines()
        assert line.startswith("gpu_kernel_timing: nothing timed: gpu, gpu32: not measured")
        assert why in line


def test_the_device_check_script_parses_and_runs_as_a_program():
    script = ROOT / "benchmarks" / "gpu_device_check.sh"
    assert os.access(script, os.X_OK)
    proc = subprocess.run(["bash", "-n", str(script)], capture_output=True, text=True,
                          timeout=30)
    assert proc.returncode == 0, proc.stderr
    text = script.read_text()
    # the device checks run on the GPU, never the simulator, and call the timing script
    assert "RINGBOX_GPU_TESTS=device" in text and "unset NUMBA_ENABLE_CUDASIM" in text
    assert "benchmarks/gpu_kernel_timing.py" in text
