"""Integrators: a step built from kernels. Each exposes ``step(state, h, forces)``."""
