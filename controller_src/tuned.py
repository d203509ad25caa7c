"""Default controller parameters shipped in the FMUs: the tuner's results, one budget for both.

Both sets were written by ``flexjoint tune`` on the runs of ``scenarios/tune_nominal.toml``
(2000 deg/s from rest, then a -1 mN.m load step at 2 s), ``scenarios/tune_noise.toml`` (the
same step, then Fig. 9b's measurement noise from 1.5 s to 10 s, another seed) and
``scenarios/tune_rig.toml`` (the first case on the rig of Fig. 10: both speeds measured by the
encoders), default plant, with the same budget: population 50, 40 generations (2050
evaluations), seed 1, the search box ``flexjoint.studies.tuning.BOUNDS``, and the cases'
requirements held (``--hold-requirements``: settled within 0.2 s with the true speeds, within
1 % overshoot and 0.3 s on the rig; each percent or second above costs 100).  The PID first,
on that cost alone (so it is the best fixed-gain PID this search finds); then the fuzzy PID,
started from that PID (the fuzzy PID with all scales 0 is the same controller) and held to
an RMS deviation under the noise of at most 0.3 % (the PID reached 0.300 %)::

    flexjoint tune scenarios/tune_nominal.toml scenarios/tune_noise.toml \
        scenarios/tune_rig.toml --controller PID --hold-requirements -o tuned_PID.toml
    flexjoint tune scenarios/tune_nominal.toml scenarios/tune_noise.toml \
        scenarios/tune_rig.toml --controller FuzzyPID --hold-requirements \
        --start-from tuned_PID.toml --rms-limit 0.3

Costs reached (``flexjoint.studies.tuning``): PID 1.6806 (RMS 0.300 %), FuzzyPID 1.5987 with
every requirement and the RMS limit met (RMS 0.268 %): lower on both.  Standard library only:
this module runs inside the FMUs.
"""

from __future__ import annotations

__all__ = ["FUZZY_TUNED", "PID_TUNED"]

PID_TUNED: dict[str, float] = {
    "u_max": 24.0,
    "Kp0": 3.2612435998673095,
    "Ki0": 14.468450353834058,
    "Kd0": 0.19234640083475252,
    "k_sync": 0.06060812455975295,
    "tau_de": 0.004403292498119278,
}

FUZZY_TUNED: dict[str, float] = {
    "u_max": 24.0,
    "Kp0": 3.3146954211473174,
    "Ki0": 14.008240394192242,
    "Kd0": 0.19473690373478936,
    "k_sync": 0.09195846691846432,
    "tau_de": 0.005077635718372029,
    "q_e": 0.4019064978072645,
    "q_de": 0.011931799876991495,
    "s_Kp": 0.6063723919831876,
    "s_Ki": -2.9062939404677968,
    "s_Kd": -2.7694831599900384e-05,
}
