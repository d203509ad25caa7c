"""The co-simulation master: fmpy's FMI host, the fixed-step stepping and orderings, step and noise events."""
