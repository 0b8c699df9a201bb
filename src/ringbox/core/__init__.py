"""The simulator: units and config, the shearing box, the state, the loop, the run file, and
the parts chosen by name (integrators/, gravity/, collision_laws.py) over numba kernels/."""
