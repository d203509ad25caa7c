"""Default controller parameters shipped in the FMUs (provisional hand-set values).

Both controllers get their defaults here, from one place.
"""

from __future__ import annotations

__all__ = ["FUZZY_TUNED", "PID_TUNED"]

PID_TUNED: dict[str, float] = {
    "Kp0": 1.0, "Ki0": 20.0, "Kd0": 0.0, "u_max": 24.0, "k_sync": 0.5, "tau_de": 0.0,
}

FUZZY_TUNED: dict[str, float] = {
    **PID_TUNED,
    "q_e": 0.1, "q_de": 0.01, "s_Kp": 0.2, "s_Ki": 4.0, "s_Kd": 0.0,
}
