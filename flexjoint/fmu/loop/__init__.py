"""The closed loop as one FMU, ``FlexibleJointLoop``: the fuzzy PID and the plant cores together.

Nothing here computes physics: the slave steps :class:`flexjoint.fmu.loop.closed_loop.ClosedLoop`,
which calls the cores of ``plant_src`` and ``controller_src``; ``flexjoint build`` bundles
those packages and ``closed_loop.py`` beside this one.
"""
