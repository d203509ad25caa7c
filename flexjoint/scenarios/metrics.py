"""Figures of merit of a speed response against its setpoint (docs/scenarios.md, "Metrics").

All functions take the sampled response ``y`` at times ``t`` and the setpoint ``r`` (SI,
non-zero; percentages are of ``|r|``).  Crossing times are interpolated linearly between
samples.  A time that does not exist (the response never rises, never settles) is None,
which ``metrics.json`` writes as ``null``.

The step part of a run is ``[start, first event)`` (the whole run without events): rise,
overshoot, settling and steady-state error are measured there.  After a disturbance (a step
event or the start of noise) come ``recovery_time_s`` and ``max_deviation_pct``; after the
start of noise, ``rms_deviation_pct``.

The functions of a response also take a stack of responses at the same times (an array
``(N, T)``, one response per row, as the batch engine's lanes give them) and then give each
metric as an array ``(N,)``, NaN where a response's is None: the numbers of ``N`` calls on
the rows, to the bit (each reduction runs along a row, as along a single response).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["BAND", "METRIC_NAMES", "METRIC_UNITS", "OPEN_LOOP_METRICS", "VIBRATION_METRICS",
           "Metrics", "disturbance_metrics", "measured_metrics", "metric_unit", "noise_metrics",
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

Metrics = dict[str, float | None] | dict[str, np.ndarray]
"""What a metric function gives: numbers (None where a time does not exist) for one response,
arrays (NaN there) for a stack."""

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


def step_metrics(t: np.ndarray, y: np.ndarray, r: float) -> Metrics:
    """Rise (10-90 %), overshoot, settling (+-2 %) and steady-state error of a step.

    Parameters
    ----------
    t : numpy.ndarray
        Times (s) of the step part of the run; ``t[0]`` is the step's time.
    y : numpy.ndarray
        The response at ``t``, or a stack of responses (one per row: see the module
        docstring).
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
    responses, one = _stacked(y)
    return _unstacked(_step_stack(t, responses, r), one)


def _step_stack(t: np.ndarray, y: np.ndarray, r: float) -> dict[str, np.ndarray]:
    """:func:`step_metrics` of the responses ``y`` (N, T), NaN for None."""
    sign = math.copysign(1.0, r)
    overshoot = np.maximum(0.0, np.max(sign * (y - r), axis=1)) / abs(r) * 100.0
    first = y[:, 0]
    low = _first_crossings(t, sign * y, sign * (first + 0.1 * (r - first)))
    high = _first_crossings(t, sign * y, sign * (first + 0.9 * (r - first)))
    tail = _at(y, t >= t[0] + 0.9 * (t[-1] - t[0]))
    return {
        "overshoot_pct": overshoot,
        "rise_time_s": high - low,
        "settling_time_s": _settle_stack(t, y, r) - t[0],
        "steady_state_error_pct": np.abs(r - np.mean(tail, axis=1)) / abs(r) * 100.0,
    }


def disturbance_metrics(t: np.ndarray, y: np.ndarray, r: float, t_event: float) -> Metrics:
    """Recovery from a disturbance at ``t_event``, and the largest deviation after it.

    Parameters
    ----------
    t : numpy.ndarray
        Times (s) of the whole run.
    y : numpy.ndarray
        The response at ``t``, or a stack of responses (one per row).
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
    responses, one = _stacked(y)
    return _unstacked(_disturbance_stack(t, responses, r, t_event), one)


def _disturbance_stack(t: np.ndarray, y: np.ndarray, r: float, t_event: float
                       ) -> dict[str, np.ndarray]:
    """:func:`disturbance_metrics` of the responses ``y`` (N, T), NaN for None."""
    after = t >= t_event - 1e-9
    entry = _settle_stack(t[after], _at(y, after), r)
    return {
        "recovery_time_s": np.maximum(0.0, entry - t_event),  # NaN stays NaN
        "max_deviation_pct": np.max(np.abs(_at(y, after) - r), axis=1) / abs(r) * 100.0,
    }


def noise_metrics(t: np.ndarray, y: np.ndarray, r: float, t_noise: float) -> Metrics:
    """RMS deviation from the setpoint after noise starts, as a percentage of ``|r|``.

    Parameters
    ----------
    t : numpy.ndarray
        Times (s) of the whole run.
    y : numpy.ndarray
        The response at ``t``, or a stack of responses (one per row).
    r : float
        The setpoint, non-zero.
    t_noise : float
        When the noise starts, s.

    Returns
    -------
    dict
        ``rms_deviation_pct``.
    """
    responses, one = _stacked(y)
    return _unstacked(_noise_stack(t, responses, r, t_noise), one)


def _noise_stack(t: np.ndarray, y: np.ndarray, r: float, t_noise: float
                 ) -> dict[str, np.ndarray]:
    """:func:`noise_metrics` of the responses ``y`` (N, T)."""
    after = t >= t_noise - 1e-9
    rms = np.sqrt(np.mean((_at(y, after) - r) ** 2, axis=1))
    return {"rms_deviation_pct": rms / abs(r) * 100.0}


def response_metrics(t: np.ndarray, y: np.ndarray, r: float, disturbance: float | None = None,
                     noise: float | None = None) -> Metrics:
    """Every metric of a run: step part, IAE, and those of its disturbance and noise.

    Parameters
    ----------
    t : numpy.ndarray
        Times (s) of the whole run.
    y : numpy.ndarray
        The response at ``t``, or a stack of responses (one per row).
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
    y, one = _stacked(y)
    step_part = t < disturbance - 1e-9 if disturbance is not None else np.ones(len(t), bool)
    if np.count_nonzero(step_part) >= 2:
        result = _step_stack(t[step_part], _at(y, step_part), r)
    else:  # the first event comes at the start: there is no step response to measure
        result = {name: np.full(len(y), np.nan) for name in STEP_METRICS[:-1]}
    error = np.abs(r - y)
    result["iae"] = np.sum(0.5 * (error[:, 1:] + error[:, :-1]) * np.diff(t), axis=1)
    if disturbance is not None:
        result.update(_disturbance_stack(t, y, r, disturbance))
    if noise is not None:
        result.update(_noise_stack(t, y, r, noise))
    return _unstacked(result, one)


def settle_time(t: np.ndarray, y: np.ndarray, r: float) -> float | None | np.ndarray:
    """The time of the last entry of ``y`` into +-2 % of ``r`` (None when outside at the end).

    Parameters
    ----------
    t : numpy.ndarray
        Times (s).
    y : numpy.ndarray
        The response at ``t``, or a stack of responses (one per row).
    r : float
        The setpoint, non-zero.

    Returns
    -------
    float or None, or ndarray
        ``t[0]`` when ``y`` never leaves the band; the interpolated crossing of the band edge
        after the last sample outside it; None when the last sample is outside.  For a stack,
        one time per response, NaN for None.
    """
    responses, one = _stacked(y)
    times = _settle_stack(t, responses, r)
    return (None if math.isnan(times[0]) else float(times[0])) if one else times


def _settle_stack(t: np.ndarray, y: np.ndarray, r: float) -> np.ndarray:
    """:func:`settle_time` of the responses ``y`` (N, T), NaN for None."""
    deviation = np.abs(y - r) - BAND * abs(r)
    outside = deviation > 0
    last = outside.shape[1] - 1 - np.argmax(outside[:, ::-1], axis=1)
    times = np.where(outside.any(axis=1), np.nan, t[0])
    inside = np.flatnonzero(outside.any(axis=1) & (last < outside.shape[1] - 1))
    k = last[inside]
    d0, d1 = deviation[inside, k], deviation[inside, k + 1]
    times[inside] = t[k] + (t[k + 1] - t[k]) * d0 / (d0 - d1)
    return times


def _first_crossings(t: np.ndarray, y: np.ndarray, level: np.ndarray) -> np.ndarray:
    """When each response (a row of ``y``) first reaches its ``level``, interpolated; NaN
    when it never does."""
    above = y >= level[:, None]
    first = np.argmax(above, axis=1)
    times = np.where(above.any(axis=1), t[0], np.nan)
    later = np.flatnonzero(first > 0)
    k = first[later]
    y0, y1 = y[later, k - 1], y[later, k]
    times[later] = t[k - 1] + (t[k] - t[k - 1]) * (level[later] - y0) / (y1 - y0)
    return times


def open_loop_metrics(t: np.ndarray, omega1: np.ndarray, omega2: np.ndarray) -> Metrics:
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
        The speeds of joints I and II, rad/s (or stacks of them, one run per row).

    Returns
    -------
    dict
        ``final_omega1_rad_s``, ``final_omega2_rad_s``, ``ring_frequency_hz`` and
        ``damping_ratio`` (None when fewer than three maxima ring).
    """
    if np.ndim(omega1) == 1:
        return _open_loop(t, omega1, omega2)
    each = [_open_loop(t, first, second) for first, second in zip(omega1, omega2)]
    return {name: np.array([np.nan if m[name] is None else m[name] for m in each])
            for name in OPEN_LOOP_METRICS}


def _open_loop(t: np.ndarray, omega1: np.ndarray, omega2: np.ndarray
               ) -> dict[str, float | None]:
    """:func:`open_loop_metrics` of one run."""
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
                      disturbance: float | None = None) -> Metrics:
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
        The spring's twist ``theta1 - theta2`` (rad), or a stack of them (one per row).
    e_a : numpy.ndarray
        The voltage as the master records it (V): entry ``k`` held over the step that ended
        at ``t_k``, entry 0 the start value; stacked as ``twist``.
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
    twists, one = _stacked(twist)
    commands, _ = _stacked(e_a)
    if disturbance is None:
        part = np.ones(len(t), dtype=bool)
        commands = commands[:, 1:]
    else:
        part = t >= disturbance - 1e-9
        commands = _at(commands, part)
    values, times = _at(twists, part), t[part]
    steady = np.mean(_at(values, times >= times[0] + 0.9 * (times[-1] - times[0])), axis=1)
    offset = values - steady[:, None]
    signs = np.sign(offset)
    reached = signs != signs[:, :1]
    # each response's swing: from where it first reaches its steady twist (all of it when
    # it starts there; none, a swing of 0, when it never gets there)
    start = np.where(offset[:, 0] == 0.0, 0,
                     np.where(reached.any(axis=1), np.argmax(reached, axis=1), len(times)))
    swing = np.where(np.arange(len(times)) >= start[:, None], np.abs(offset), 0.0)
    squares = offset * offset
    mean_square = np.array([np.mean(squares[k, first:]) if first < len(times) else 0.0
                            for k, first in enumerate(start.tolist())])
    steps = np.diff(commands, axis=1)
    return _unstacked({
        "twist_peak_mrad": np.max(swing, axis=1) * 1e3,
        "twist_rms_mrad": np.sqrt(mean_square) * 1e3,
        "effort_rms_v": (np.sqrt(np.mean(steps * steps, axis=1)) if steps.shape[1]
                         else np.zeros(len(steps))),
    }, one)


def _stacked(y: np.ndarray) -> tuple[np.ndarray, bool]:
    """``y`` as a stack of responses (N, T), and whether it was a single response."""
    y = np.asarray(y, dtype=float)
    return (y[None, :], True) if y.ndim == 1 else (y, False)


def _at(y: np.ndarray, when: np.ndarray) -> np.ndarray:
    """The columns ``when`` of the stack ``y``, C-contiguous: a reduction along a row then
    adds its entries as along a single response (numpy's pairwise sum)."""
    return np.ascontiguousarray(y[:, when])


def _unstacked(values: dict[str, np.ndarray], one: bool) -> Metrics:
    """The metrics of a stack as given back: numbers (None for NaN) for a single response."""
    if not one:
        return values
    return {name: None if math.isnan(v[0]) else float(v[0]) for name, v in values.items()}
