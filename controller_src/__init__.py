"""Controller cores of flexjoint: the fuzzy engine of Table 1 and the discrete (fuzzy) PID.

Pure numerical code (Python standard library and numpy only, no FMI): the ``FuzzyPID`` and
``PID`` FMUs bundle this package under another name, so its modules import each other
relatively. See section 4 of the paper (Table 1, eqs. 15-22) and docs/controllers.md.
"""
