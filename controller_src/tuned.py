"""Default controller parameters shipped in the FMUs: the tuner's results, one budget for both.

Both sets were written by ``flexjoint tune`` on the runs of ``scenarios/tune_nominal.toml``
(2000 deg/s from rest, then a -1 mN.m load step at 2 s) and ``scenarios/tune_noise.toml``
(the same step, then Fig. 9b's measurement noise from 1.5 s, another seed), default plant,
with the same budget: population 50, 40 generations (2050 evaluations), seed 1, the search
box ``flexjoint.tuning.BOUNDS``::

    flexjoint tune scenarios/tune_nominal.toml scenarios/tune_noise.toml --controller PID
    flexjoint tune scenarios/tune_nominal.toml scenarios/tune_noise.toml --controller FuzzyPID

Costs reached (``flexjoint.tuning``): PID 0.8204, FuzzyPID 1.0107.  After these runs the
tuner was changed to draw the noise case's samples exactly as the master does (the same
seeded stream, from the same step), so a rerun searches on another realisation of the same
noise and may land a little elsewhere.  Standard library only: this module runs inside the
FMUs.
"""

from __future__ import annotations

__all__ = ["FUZZY_TUNED", "PID_TUNED"]

PID_TUNED: dict[str, float] = {
    "Kp0": 3.4731726282849342,
    "Ki0": 16.889905316042373,
    "Kd0": 0.18935971625604256,
    "u_max": 24.0,
    "k_sync": 0.06520389022826434,
    "tau_de": 0.007307708423833999,
}

FUZZY_TUNED: dict[str, float] = {
    "Kp0": 4.471054344617555,
    "Ki0": 35.83625928160323,
    "Kd0": 0.11665574476942223,
    "u_max": 24.0,
    "k_sync": 0.13937198118479355,
    "tau_de": 0.010669745704772516,
    "q_e": 0.6307319505164755,
    "q_de": 0.0040656223582641385,
    "s_Kp": 1.11957241908117,
    "s_Ki": 26.110253374390613,
    "s_Kd": -0.08114646604176186,
}
