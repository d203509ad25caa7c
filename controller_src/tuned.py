"""Default controller parameters shipped in the FMUs: the tuner's results, one budget for both.

Both sets were written by ``flexjoint tune`` on the runs of ``scenarios/tune_nominal.toml``
(2000 deg/s from rest, then a -1 mN.m load step at 2 s) and ``scenarios/tune_noise.toml``
(the same step, then Fig. 9b's measurement noise from 1.5 s to 10 s, another seed), default
plant, with the same budget: population 50, 40 generations (2050 evaluations), seed 1, the
search box ``flexjoint.studies.tuning.BOUNDS``.  The PID first, on the documented cost alone (so it
is the best fixed-gain PID this search finds); then the fuzzy PID, started from that PID (the
fuzzy PID with all scales 0 is the same controller) and held to an RMS deviation under the
noise of at most 0.2 % (the PID reached 0.2066 %), every percent above it costing 100::

    flexjoint tune scenarios/tune_nominal.toml scenarios/tune_noise.toml --controller PID \
        -o tuned_PID.toml
    flexjoint tune scenarios/tune_nominal.toml scenarios/tune_noise.toml --controller FuzzyPID \
        --start-from tuned_PID.toml --rms-limit 0.2

Costs reached (``flexjoint.studies.tuning``): PID 0.9071 (RMS 0.2066 %), FuzzyPID 0.8768 with the
limit met (RMS 0.2000 %): lower on both.  Standard library only: this module runs inside the
FMUs.
"""

from __future__ import annotations

__all__ = ["FUZZY_TUNED", "PID_TUNED"]

PID_TUNED: dict[str, float] = {
    "u_max": 24.0,
    "Kp0": 2.4078496433310224,
    "Ki0": 12.544647755211244,
    "Kd0": 0.16092237763072476,
    "k_sync": 0.09682504779658885,
    "tau_de": 0.010885695578523336,
}

FUZZY_TUNED: dict[str, float] = {
    "u_max": 24.0,
    "Kp0": 2.214830861744865,
    "Ki0": 10.262901692589963,
    "Kd0": 0.15629669682365463,
    "k_sync": 0.09783626057064687,
    "tau_de": 0.007470699424878442,
    "q_e": 0.21125743616526071,
    "q_de": 0.011005576971593108,
    "s_Kp": 0.36647691499891666,
    "s_Ki": -0.20891195264176599,
    "s_Kd": -0.021925437502822512,
}
