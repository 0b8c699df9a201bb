"""Shared test helpers."""

import pytest


def on_one_and_two_threads(fn):
    """[fn() on 1 numba thread, fn() on 2 (or as many as numba has)]; the thread count is
    restored afterwards. For the kernels' promise that the thread count changes no bit."""
    import numba

    saved = numba.get_num_threads()
    out = []
    try:
        for threads in (1, min(2, numba.config.NUMBA_NUM_THREADS)):
            numba.set_num_threads(threads)
            out.append(fn())
    finally:
        numba.set_num_threads(saved)
    return out


def buildable(cls):
    """Skip a solver this process cannot build (gpu, gpu32 without a CUDA GPU: they are held
    to the same checks under numba's simulator in tests/test_gpu_gravity.py)."""
    if not cls.available():
        pytest.skip(f"{cls.name} needs a CUDA GPU (tests/test_gpu_gravity.py: simulator)")
    return cls
