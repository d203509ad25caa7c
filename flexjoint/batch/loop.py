"""The closed loop for many lanes at once: :class:`~flexjoint.fmu.loop.closed_loop.ClosedLoop`
stepped as arrays.

Each lane is one closed loop (a controller core and a plant core in gauss-seidel order, the
command computed from the outputs at ``t`` acting on ``[t, t + h)``) with its own plant and
controller parameters and its own input schedules (setpoint, load torque, the noise added to
the speeds the controller sees).  All lanes share the step ``h`` and are stepped together:
the controller laws of :mod:`flexjoint.batch.control`, then the plants of
:mod:`flexjoint.batch.plant`.  A lane without a controller holds a given voltage (the
uncontrolled joint).

What a run records is laid out as the master records a co-simulation (``docs/scenarios.md``):
row 0 at the start, row ``k`` after step ``k``; a plant output is its value at the row's time,
``e_a`` the command held over the step that ended there (row 0: its start value, 0).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from flexjoint.batch.control import FuzzyPidLanes, PidLanes
from flexjoint.batch.plant import PlantLanes
from flexjoint.fmu.plant.core import STATE_NAMES

__all__ = ["CONTROLLERS", "RECORDABLE", "BatchLoop", "BatchRun"]

CONTROLLERS = ("FuzzyPID", "PID")
"""The controller cores a lane may have (or none: the voltage is given)."""

RECORDABLE = (*STATE_NAMES, "e_a")
"""The signals a run can record: the plant's state and the command."""

_STATE_INDEX = {name: k for k, name in enumerate(STATE_NAMES)}


@dataclass(frozen=True)
class BatchRun:
    """What :meth:`BatchLoop.run` recorded.

    Attributes
    ----------
    time : ndarray (steps + 1,)
        ``k h``.
    signals : dict
        Name -> ndarray (steps + 1, N): column ``l`` is lane ``l``'s signal.  From the row
        of a step a lane's plant discarded on, the lane's values are NaN.
    discarded : dict
        Lane -> (the step it failed at, ``"plant"`` or ``"controller"``, why), for lanes whose
        plant discarded a step (its result not finite, say) or whose controller's command or
        state was not finite: the steps the FMUs would discard, for the reasons they log.
    """

    time: np.ndarray
    signals: dict[str, np.ndarray]
    discarded: dict[int, tuple[int, str, str]]


class BatchLoop:
    """``N`` closed loops stepped together (the module docstring).

    Parameters
    ----------
    controller : {"FuzzyPID", "PID"} or None
        The controller core of every lane; None: each lane holds a given voltage.
    controller_params : sequence of mappings
        Each lane's controller parameters, named as in the FMU (ignored without controller).
    plants : sequence of mappings, or PlantLanes
        Each lane's plant parameters (SI, defaults filled in where missing), already valid;
        or the plants of another loop with the same step, to share their integrators (the
        matrices they have computed).
    h : float
        The communication step (s).
    """

    def __init__(self, controller: str | None, controller_params: Sequence[Mapping[str, float]],
                 plants: Sequence[Mapping[str, float]] | PlantLanes, h: float) -> None:
        if controller is not None and controller not in CONTROLLERS:
            raise ValueError(f"unknown controller {controller!r} (known: {CONTROLLERS})")
        if not isinstance(plants, PlantLanes):
            plants = PlantLanes(plants, h)
        self.lanes = plants.lanes
        if plants.n > plants.lanes:  # a single lane, run twice (see PlantLanes)
            controller_params = [*controller_params] * plants.n
        if plants.h != h:
            raise ValueError(f"plants stepped at {plants.h} s, not {h} s")
        if controller is not None and len(controller_params) != plants.n:
            raise ValueError("one set of controller parameters per lane")
        self.controller = controller
        self.n = plants.n
        self.h = h
        self.plants = plants
        law = {"FuzzyPID": FuzzyPidLanes, "PID": PidLanes}.get(controller)
        self.law = law(controller_params, h) if law is not None else None

    def run(self, steps: int, *, omega_ref: float | np.ndarray = 0.0,
            tau_d2: float | np.ndarray = 0.0, e_a: float | np.ndarray | None = None,
            noise_omega2: np.ndarray | None = None, noise_omega1: np.ndarray | None = None,
            record: Sequence[str] = ("omega2",), e_a_start: float = 0.0,
            stop: Callable[[int, dict[str, np.ndarray]], np.ndarray] | None = None,
            every: int = 50) -> BatchRun:
        """Run every lane from rest for ``steps`` steps.

        Parameters
        ----------
        steps : int
            Communication steps.
        omega_ref, tau_d2 : float or ndarray
            The setpoint (rad/s) and the load torque (N.m) held over each step: a number, or
            an array broadcast to ``(steps, N)`` (row ``k`` held over ``[t_k, t_k + h)``).
        e_a : float or ndarray, optional
            Without a controller: the voltage held over each step (default 0), broadcast
            likewise; with one: added to its command (noise on the plant's input).
        noise_omega2, noise_omega1 : ndarray, optional
            Added to the speeds of joints II and I the controller sees, broadcast likewise.
        record : sequence of str
            Signals of :data:`RECORDABLE` to record.
        e_a_start : float
            The recorded ``e_a`` of row 0 (the plant's input before the first step).
        stop : callable, optional
            Called before the first step and every ``every`` steps with the number of rows
            recorded so far and the signals; returns which lanes to stop there (an array of
            bool, or None): a stopped lane is no longer stepped and its later rows are NaN
            (its discarded entry reads ``"stopped"``).
        every : int
            See ``stop``.

        Returns
        -------
        BatchRun
        """
        unknown = [name for name in record if name not in RECORDABLE]
        if unknown:
            raise ValueError(f"cannot record {unknown} (recordable: {RECORDABLE})")
        n, plants, law = self.n, self.plants, self.law
        plants.reset()
        if law is not None:
            law.reset()
        ref = _schedule(omega_ref, steps, n)
        tau = _schedule(tau_d2, steps, n)
        voltage = None if e_a is None and law is not None else _schedule(
            0.0 if e_a is None else e_a, steps, n)
        noise2 = None if noise_omega2 is None else _schedule(noise_omega2, steps, n)
        noise1 = None if noise_omega1 is None else _schedule(noise_omega1, steps, n)
        signals = {name: np.empty((steps + 1, n)) for name in record}
        states = [(signals[name], _STATE_INDEX[name]) for name in record if name != "e_a"]
        command = signals.get("e_a")
        z = plants.z
        for out, index in states:
            out[0] = z[:, index]
        if command is not None:
            command[0] = e_a_start
        live = np.ones(n, dtype=bool)
        all_live = True
        failed: dict[int, tuple[int, str, str]] = {}
        halt = None if stop is None else stop(1, signals)
        if halt is not None and halt.any():
            for lane in np.flatnonzero(halt[:self.lanes]).tolist():
                failed[lane] = (0, "", "stopped")
                live[lane] = all_live = False
        for k in range(steps):
            if law is None:
                u = voltage[k]
            else:
                omega2 = z[:, 3] if noise2 is None else z[:, 3] + noise2[k]
                omega1 = z[:, 1] if noise1 is None else z[:, 1] + noise1[k]
                u = law.step(ref[k], omega2, omega1)
                unfinite = law.unfinite(u)
                if unfinite.any():
                    for lane in np.flatnonzero(unfinite & live).tolist():
                        failed[lane] = (k, "controller", _controller_refusal(
                            u[lane], law, lane, ref[k], omega2, omega1))
                        live[lane] = all_live = False
                if voltage is not None:
                    u = u + voltage[k]
            refused = plants.step(u, tau[k], None if all_live else live)
            for lane in refused.tolist():
                failed[lane] = (k, "plant", plants.discarded[lane])
                live[lane] = all_live = False
            for out, index in states:
                out[k + 1] = z[:, index]
            if command is not None:
                command[k + 1] = u
            if stop is not None and (k + 1) % every == 0 and k + 1 < steps:
                halt = stop(k + 2, signals)
                if halt is not None:
                    for lane in np.flatnonzero(halt[:self.lanes] & live[:self.lanes]).tolist():
                        failed[lane] = (k + 1, "", "stopped")
                        live[lane] = all_live = False
                    if self.lanes < n and not live[0]:
                        live[1:] = False
        for lane, (k, _, _) in failed.items():
            for out in signals.values():
                out[k + 1:, lane] = np.nan
        if self.lanes < n:
            signals = {name: out[:, :self.lanes] for name, out in signals.items()}
            failed = {lane: why for lane, why in failed.items() if lane < self.lanes}
        return BatchRun(np.arange(steps + 1) * self.h, signals, failed)


def _controller_refusal(u: float, law: PidLanes, lane: int, ref: np.ndarray,
                        omega2: np.ndarray, omega1: np.ndarray) -> str:
    """Why the controller FMU refuses a step whose command or state is not finite."""
    state = (law.integral[lane], law.e_prev[lane], law.de_filt[lane], 1.0)
    speeds = (float(np.broadcast_to(ref, omega2.shape)[lane]), float(omega2[lane]),
              float(omega1[lane]))
    return (f"the command or the PID state is not finite (e_a = {float(u)!r}, state "
            f"{tuple(float(v) for v in state)!r}): the speeds omega_ref = {speeds[0]!r}, "
            f"omega2 = {speeds[1]!r}, omega1 = {speeds[2]!r} overflow float64")


def _schedule(value: float | np.ndarray, steps: int, n: int) -> np.ndarray:
    """An input's values as an array indexable by step, each row broadcast to (N,)."""
    array = np.asarray(value, dtype=float)
    if array.ndim == 0:
        return np.full((steps, 1), float(array))
    if array.ndim == 1:
        array = array[:, None]
    if array.shape[0] < steps or array.shape[1] not in (1, n):
        raise ValueError(f"an input schedule of shape {array.shape} for {steps} steps and "
                         f"{n} lanes")
    return array
