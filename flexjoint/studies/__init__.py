"""Studies over many runs: tuning, parameter sweeps and their executors, the fuzzy rule surfaces."""
