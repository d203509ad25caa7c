"""Scenario files and their runs: schema and checks, runner, metrics, units, the output folder."""
