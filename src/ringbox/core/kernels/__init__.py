"""numba kernels: plain functions over arrays, compiled with cache=True."""
