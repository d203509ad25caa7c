"""Scenario files and their runs: the schema and its checks, the runner, metrics, units and the output folder."""
