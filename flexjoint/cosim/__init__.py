"""The co-simulation master: fmpy's FMI host, fixed-step stepping, orderings and events."""
