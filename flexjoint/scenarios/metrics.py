"""Figures of merit of a speed response against its setpoint (docs/scenarios.md, "Metrics").

All functions take the sampled response ``y`` at times ``t`` and the setpoint ``r`` (SI,
non-zero; percentages are of ``|r|``).  Crossing times are interpolated linearly between
samples.  A time that does not exist (the response never rises, never settles) is None,
which ``metrics.json`` writes as ``null``.

The step part of a run is ``[start, first event)`` (the whole run without events): rise,
overshoot, settling and steady-state error are measured there.  After a disturbance (a step
event or the start of noise) come ``recovery_time_s`` and ``max_deviation_pct``; after the
start of noise, ``rms_deviation_pct``.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["BAND", "METRIC_NAMES", "METRIC_UNITS", "OPEN_LOOP_METRICS", "VIBRATION_METRICS",
           "disturbance_metrics", "measured_metrics", "metric_unit", "noise_metrics",
           "open_loop_metrics", "response_metrics", "settle_time", "step_metrics",
           "vibration_metrics"]

BAND = 0.02
"""Half-width of the settling band, a fraction of the setpoint (+-2 %)."""

OPEN_LOOP_METRICS = ("final_omega1_rad_s", "final_omega2_rad_s", "ring_frequency_hz",
                     "damping_ratio")
"""What an open-loop run of the plant shows (no setpoint): :func:`open_loop_metrics`."""

VIBRATION_METRICS = ("twist_peak_mrad", "twist_rms_mrad", "effort_rms_v")
"""The spring's vibration and the control effort (:func:`vibration_metrics`)."""

METRIC_NAMES = ("overshoot_pct", "rise_time_s", "settling_time_s", "steady_state_error_pct",
                "iae", "recovery_time_s", "max_deviation_pct", "rms_deviation_pct",
                *VIBRATION_METRICS, *OPEN_LOOP_METRICS)
"""Every metric a run may report, in table order."""

METRIC_UNITS = {"overshoot_pct": "%", "rise_time_s": "s", "settling_time_s": "s",
                "steady_state_error_pct": "%", "iae": None, "recovery_time_s": "s",
                "max_deviation_pct": "%", "rms_deviation_pct": "%",
                "twist_peak_mrad": "mrad", "twist_rms_mrad": "mrad", "effort_rms_v": "V",
                "final_omega1_rad_s": "rad/s", "final_omega2_rad_s": "rad/s",
                "ring_frequency_hz": "Hz", "damping_ratio": "1"}
"""The unit of each metric; ``iae``'s is the output's unit times s (see :func:`metric_unit`)."""

STEP_METRICS = ("overshoot_pct", "rise_time_s", "settling_time_s", "steady_state_error_pct",
                "iae")
"""The metrics of every run that has a setpoint and a metrics output."""


def metric_unit(name: str, output_unit: str | None) -> str | None:
    """The unit of metric ``name`` for a metrics output in ``output_unit``.

    Parameters
    ----------
    name : str
        A name of :data:`METRIC_NAMES`.
    output_unit : str or None
        The unit of the measured output (``rad/s``), None when unknown.

    Returns
    -------
    str or None
        ``%`` or ``s``; for ``iae`` the output's unit times s (``rad`` for ``rad/s``, ``A.s``
        for ``A``), None when the output's unit is unknown.

    Examples
    --------
    >>> metric_unit("iae", "rad/s"), metric_unit("settling_time_s", None)
    ('rad', 's')
    """
    if name != "iae":
        return METRIC_UNITS[name]
    if output_unit is None:
        return None
    return output_unit[:-2] if output_unit.endswith("/s") else f"{output_unit}.s"


def measured_metrics(has_output: bool, disturbance: float | None, noise: float | None
                     ) -> tuple[str, ...]:
    """The metrics a run with a setpoint reports, in table order: :func:`response_metrics`'s,
    then :func:`vibration_metrics`' (from the plant's angles and voltage, which a run records
    unless its scenario's ``record`` leaves them out).

    Parameters
    ----------
    has_output : bool
        Whether the scenario has a setpoint and a metrics output (without: none).
    disturbance, noise : float or None
        The run's first event and the start of its noise, as for :func:`response_metrics`.

    Returns
    -------
    tuple of str
    """
    if not has_output:
        return ()
    names = list(STEP_METRICS)
    if disturbance is not None:
        names += ["recovery_time_s", "max_deviation_pct"]
    if noise is not None:
        names.append("rms_deviation_pct")
    return (*names, *VIBRATION_METRICS)


def step_metrics(t: np.ndarray, y: np.ndarray, r: float) -> dict[str, float | None]:
    """Rise (10-90 %), overshoot, settling (+-2 %) and steady-state error of a step.

    Parameters
    ----------
    t, y : numpy.ndarray
        Times (s) and response of the step part of the run; ``t[0]`` is the step's time.
    r : float
        The setpoint, non-zero.

    Returns
    -------
    dict
        ``overshoot_pct`` (0 when the response stays below ``r``), ``rise_time_s`` (from
        10 % to 90 % of the way from ``y[0]`` to ``r``), ``settling_time_s`` (from ``t[0]``
        to the last entry into +-2 % of ``r``; None when outside at the end) and
        ``steady_state_error_pct`` (``|r - mean(y)|`` over the last 10 % of the part).
    """
    sign = math.copysign(1.0, r)
    overshoot = max(0.0, float(np.max(sign * (y - r)))) / abs(r) * 100.0
    low = _first_crossing(t, sign * y, sign * (y[0] + 0.1 * (r - y[0])))
    high = _first_crossing(t, sign * y, sign * (y[0] + 0.9 * (r - y[0])))
    rise = high - low if low is not None and high is not None else None
    entry = settle_time(t, y, r)
    tail = y[t >= t[0] + 0.9 * (t[-1] - t[0])]
    return {
        "overshoot_pct": overshoot,
        "rise_time_s": rise,
        "settling_time_s": entry - t[0] if entry is not None else None,
        "steady_state_error_pct": abs(r - float(np.mean(tail))) / abs(r) * 100.0,
    }


def disturbance_metrics(t: np.ndarray, y: np.ndarray, r: float, t_event: float
                        ) -> dict[str, float | None]:
    """Recovery from a disturbance at ``t_event``, and the largest deviation after it.

    Parameters
    ----------
    t, y : numpy.ndarray
        Times (s) and response of the whole run.
    r : float
        The setpoint, non-zero.
    t_event : float
        When the disturbance starts, s.

    Returns
    -------
    dict
        ``recovery_time_s``: from ``t_event`` until ``y`` re-enters +-2 % of ``r`` for good
        (0 when it never leaves; None when outside at the end); ``max_deviation_pct``: the
        largest ``|y - r|`` from ``t_event`` on.
    """
    after = t >= t_event - 1e-9
    entry = settle_time(t[after], y[after], r)
    return {
        "recovery_time_s": max(0.0, entry - t_event) if entry is not None else None,
        "max_deviation_pct": float(np.max(np.abs(y[after] - r))) / abs(r) * 100.0,
    }


def noise_metrics(t: np.ndarray, y: np.ndarray, r: float, t_noise: float) -> dict[str, float]:
    """RMS deviation from the setpoint after noise starts, as a percentage of ``|r|``.

    Parameters
    ----------
    t, y : numpy.ndarray
        Times (s) and response of the whole run.
    r : float
        The setpoint, non-zero.
    t_noise : float
        When the noise starts, s.

    Returns
    -------
    dict
        ``rms_deviation_pct``.
    """
    after = t >= t_noise - 1e-9
    rms = math.sqrt(float(np.mean((y[after] - r) ** 2)))
    return {"rms_deviation_pct": rms / abs(r) * 100.0}


def response_metrics(t: np.ndarray, y: np.ndarray, r: float, disturbance: float | None = None,
                     noise: float | None = None) -> dict[str, float | None]:
    """Every metric of a run: step part, IAE, and those of its disturbance and noise.

    Parameters
    ----------
    t, y : numpy.ndarray
        Times (s) and response of the whole run.
    r : float
        The setpoint, non-zero.
    disturbance : float, optional
        Time of the first event (a step or the start of noise), s; it ends the step part.
    noise : float, optional
        When noise starts, s.

    Returns
    -------
    dict
        The step metrics, ``iae`` (integral of ``|r - y|`` over the run, trapezoidal), and,
        with a disturbance, ``recovery_time_s`` and ``max_deviation_pct``; with noise,
        ``rms_deviation_pct``.
    """
    step_part = t < disturbance - 1e-9 if disturbance is not None else np.ones(len(t), bool)
    if np.count_nonzero(step_part) >= 2:
        result = step_metrics(t[step_part], y[step_part], r)
    else:  # the first event comes at the start: there is no step response to measure
        result = dict.fromkeys(("overshoot_pct", "rise_time_s", "settling_time_s",
                                "steady_state_error_pct"))
    error = np.abs(r - y)
    result["iae"] = float(np.sum(0.5 * (error[1:] + error[:-1]) * np.diff(t)))
    if disturbance is not None:
        result.update(disturbance_metrics(t, y, r, disturbance))
    if noise is not None:
        result.update(noise_metrics(t, y, r, noise))
    return result


def settle_time(t: np.ndarray, y: np.ndarray, r: float) -> float | None:
    """The time of the last entry of ``y`` into +-2 % of ``r`` (None when outside at the end).

    Parameters
    ----------
    t, y : numpy.ndarray
        Times (s) and response.
    r : float
        The setpoint, non-zero.

    Returns
    -------
    float or None
        ``t[0]`` when ``y`` never leaves the band; the interpolated crossing of the band edge
        after the last sample outside it; None when the last sample is outside.
    """
    deviation = np.abs(y - r) - BAND * abs(r)
    outside = np.flatnonzero(deviation > 0)
    if len(outside) == 0:
        return float(t[0])
    k = int(outside[-1])
    if k == len(t) - 1:
        return None
    d0, d1 = deviation[k], deviation[k + 1]
    return float(t[k] + (t[k + 1] - t[k]) * d0 / (d0 - d1))


def _first_crossing(t: np.ndarray, y: np.ndarray, level: float) -> float | None:
    above = np.flatnonzero(y >= level)
    if len(above) == 0:
        return None
    k = int(above[0])
    if k == 0:
        return float(t[0])
    y0, y1 = y[k - 1], y[k]
    return float(t[k - 1] + (t[k] - t[k - 1]) * (level - y0) / (y1 - y0))


def open_loop_metrics(t: np.ndarray, omega1: np.ndarray, omega2: np.ndarray
                      ) -> dict[str, float | None]:
    """What an open-loop test shows: the final speeds and the ring of joint II on its spring.

    The ring is read off the twist rate ``omega1 - omega2`` (it oscillates about zero while
    both joints speed up): its frequency from the mean spacing of its maxima, interpolated
    by a parabola through each maximum and its neighbours, and its damping ratio from the
    logarithmic decrement ``delta`` of successive maxima (the median, the first maximum left
    out: it carries the start), ``zeta = delta / sqrt(4 pi^2 + delta^2)``.  The final speeds
    are the means over the last whole period of the ring (the last sample without one).

    Parameters
    ----------
    t : ndarray
        Times, s, equally spaced.
    omega1, omega2 : ndarray
        The speeds of joints I and II, rad/s.

    Returns
    -------
    dict
        ``final_omega1_rad_s``, ``final_omega2_rad_s``, ``ring_frequency_hz`` and
        ``damping_ratio`` (None when fewer than three maxima ring).
    """
    times, heights = _maxima(t, omega1 - omega2)
    frequency = zeta = None
    last = np.ones(len(t), dtype=bool) if len(t) == 1 else t >= t[-1]
    if len(times) >= 3:
        frequency = float(1.0 / np.mean(np.diff(times)))
        delta = float(np.median(np.log(heights[1:-1] / heights[2:]))) if len(times) >= 4 \
            else float(np.log(heights[1] / heights[2]))
        zeta = delta / math.sqrt(4.0 * math.pi**2 + delta**2)
        last = t > t[-1] - 1.0 / frequency
    return {"final_omega1_rad_s": float(np.mean(omega1[last])),
            "final_omega2_rad_s": float(np.mean(omega2[last])),
            "ring_frequency_hz": frequency, "damping_ratio": zeta}


def _maxima(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Times and heights of the positive local maxima of ``y``, each refined by a parabola."""
    inner = np.flatnonzero((y[1:-1] > y[:-2]) & (y[1:-1] >= y[2:]) & (y[1:-1] > 0.0)) + 1
    before, peak, after = y[inner - 1], y[inner], y[inner + 1]
    curvature = before - 2.0 * peak + after
    offset = np.divide(0.5 * (before - after), curvature, out=np.zeros(len(inner)),
                       where=curvature != 0.0)
    step = t[1] - t[0] if len(t) > 1 else 0.0
    return t[inner] + offset * step, peak - 0.25 * (before - after) * offset


def vibration_metrics(t: np.ndarray, twist: np.ndarray, e_a: np.ndarray,
                      disturbance: float | None = None) -> dict[str, float]:
    """The spring's vibration about its steady twist, and the control effort.

    Both are measured where :func:`disturbance_metrics` measures (from the first event on,
    the whole run without one).  There the steady twist is the mean of ``twist`` over the
    last 10 %, and the vibration is the twist's departure from it from the moment it first
    reaches it: the spring's wind-up to a new steady twist (from rest, or after a load
    step) is left out; the twist that accelerates joint II past it, and the ringing, are not.

    Parameters
    ----------
    t : numpy.ndarray
        Times (s), one row per communication point.
    twist : numpy.ndarray
        The spring's twist ``theta1 - theta2`` (rad).
    e_a : numpy.ndarray
        The voltage as the master records it (V): row ``k`` held over the step that ended at
        ``t_k``, row 0 the start value.
    disturbance : float, optional
        Time of the first event (a step or the start of noise), s.

    Returns
    -------
    dict
        ``twist_peak_mrad`` and ``twist_rms_mrad``: the largest and the RMS departure of the
        twist from its steady value (mrad; 0 when it never passes it); ``effort_rms_v``: the
        RMS change of the voltage from one step to the next (V); without an event the first
        command, from rest, is left out.
    """
    if disturbance is None:
        part = np.ones(len(t), dtype=bool)
        commands = e_a[1:]
    else:
        part = t >= disturbance - 1e-9
        commands = e_a[part]
    values, times = twist[part], t[part]
    steady = float(np.mean(values[times >= times[0] + 0.9 * (times[-1] - times[0])]))
    offset = values - steady
    reached = np.flatnonzero(np.sign(offset) != np.sign(offset[0]))
    swing = offset if offset[0] == 0.0 else (offset[reached[0]:] if reached.size else
                                             np.zeros(1))
    steps = np.diff(commands)
    return {
        "twist_peak_mrad": float(np.max(np.abs(swing))) * 1e3,
        "twist_rms_mrad": math.sqrt(float(np.mean(swing * swing))) * 1e3,
        "effort_rms_v": math.sqrt(float(np.mean(steps * steps))) if steps.size else 0.0,
    }
