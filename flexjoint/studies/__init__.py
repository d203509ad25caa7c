"""Studies over many runs: controller tuning, parameter sweeps and their executors, the fuzzy rule surfaces."""
