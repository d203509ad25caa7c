"""The batch engine: the closed loop of the model cores for many lanes at once, as numpy arrays.

Not an FMU and not bundled into one: it imports the cores of :mod:`flexjoint.fmu` (their
equations, matrices, tables and the integrator itself) and steps ``N`` closed loops together,
each lane equal to :class:`flexjoint.fmu.loop.closed_loop.ClosedLoop` (and so to the FMUs
through the master).  Sweeps (``flexjoint sweep --engine batch``) and the tuner run on it.

=============================  ==========================================================
``flexjoint.batch.control``    the PID and fuzzy PID laws of the controller core, per lane
``flexjoint.batch.plant``      the plant core's exact step for all lanes, events per lane
``flexjoint.batch.sensing``    the encoder core per lane: the speed estimates of the rig
``flexjoint.batch.loop``       the closed loop of them, with input schedules and records
=============================  ==========================================================
"""
