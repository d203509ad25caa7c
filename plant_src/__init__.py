"""The plant core of flexjoint: eqs. (1)-(10) of the paper, its defaults and its integrator.

Pure numerical code (standard library and numpy only, no FMI): the FMUs bundle this package
under another name, so its modules import each other relatively.
"""
