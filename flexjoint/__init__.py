"""flexjoint: a flexible-joint robot and its fuzzy PID as FMI 2.0 FMUs, with an fmpy master.

The package holds the tools (build, master, scenarios, identification, tuning, CLI); the
physics lives in the core packages ``plant_src`` and ``controller_src``.
"""
