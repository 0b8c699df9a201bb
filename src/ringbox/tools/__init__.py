"""Tools around the simulator: many runs at once (sweep) and the benchmark against REBOUND
(bench)."""
