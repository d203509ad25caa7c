"""The closed loop for many lanes at once: :class:`~flexjoint.fmu.loop.closed_loop.ClosedLoop`
stepped as arrays.

Each lane is one closed loop (a controller core and a plant core in gauss-seidel order, the
command computed from the outputs at ``t`` acting on ``[t, t + h)``) with its own plant and
controller parameters and its own input schedules (setpoint, load torque, the noise added to
the speeds the controller sees).  All lanes share the step ``h`` and are stepped together:
the controller laws of :mod:`flexjoint.batch.control`, then the plants of
:mod:`flexjoint.batch.plant`.  A lane without a controller holds a given voltage (the
uncontrolled joint).

With encoders (the rig of ``scenarios/fig10_rig.toml``) the controller sees, in place of a
joint's true speed, the estimate of an encoder stepped before it
(:class:`~flexjoint.batch.sensing.EncoderLanes`, each lane its own encoder): the encoder
samples the joint's angle at ``t`` and the controller at ``t`` sees the estimate from the
counts up to ``t``, as the master's gauss-seidel run of the encoder FMUs, the controller
FMU and the plant FMU gives it.  Noise on a speed the controller sees is added to the
estimate, noise on an encoder's angle to the angle it samples (the master adds an input's
noise to the output that feeds it).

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
from flexjoint.batch.sensing import SENSED, EncoderLanes
from flexjoint.fmu.plant.core import STATE_NAMES

__all__ = ["CONTROLLERS", "MEASURED", "RECORDABLE", "BatchLoop", "BatchRun"]

CONTROLLERS = ("FuzzyPID", "PID")
"""The controller cores a lane may have (or none: the voltage is given)."""

MEASURED = {f"{speed}_measured": speed for speed in SENSED}
"""The recordable encoder estimates, by the speed they measure (the encoder FMU's output
``omega``: 0 in row 0, in row ``k + 1`` the estimate from the counts up to ``t_k``)."""

RECORDABLE = (*STATE_NAMES, "e_a", *MEASURED)
"""The signals a run can record: the plant's state, the command and, of a loop with
encoders, their estimates."""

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
        Lane -> (the step it failed at, ``"plant"``, ``"controller"`` or the encoder's name,
        why), for lanes whose plant discarded a step (its result not finite, say), whose
        controller's command or state was not finite, or whose encoder could not take its
        sample (a count beyond 2**53, an estimate that is not finite): the steps the FMUs
        would discard or refuse, for the reasons they log.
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
    encoders : mapping, optional
        The speeds the controller sees through an encoder (keys of
        :data:`~flexjoint.batch.sensing.SENSED`, ``omega1`` and/or ``omega2``), each with its
        encoder: an :class:`~flexjoint.batch.sensing.EncoderLanes` of ``N`` lanes, or each
        lane's encoder parameters (named as in the FMU; the lanes are named ``enc1`` for
        ``omega1`` and ``enc2`` for ``omega2``, as on the rig).  The encoders sample in the
        mapping's order, before the controller; a speed without one is the plant's.
    """

    def __init__(self, controller: str | None, controller_params: Sequence[Mapping[str, float]],
                 plants: Sequence[Mapping[str, float]] | PlantLanes, h: float,
                 encoders: Mapping[str, EncoderLanes | Sequence[Mapping[str, float]]]
                 | None = None) -> None:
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
        self.encoders = _encoders(encoders or {}, controller, plants, h)

    def run(self, steps: int, *, omega_ref: float | np.ndarray = 0.0,
            tau_d2: float | np.ndarray = 0.0, e_a: float | np.ndarray | None = None,
            noise_omega2: np.ndarray | None = None, noise_omega1: np.ndarray | None = None,
            noise_theta2: np.ndarray | None = None, noise_theta1: np.ndarray | None = None,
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
            Added to the speeds of joints II and I the controller sees (with an encoder, to
            its estimate), broadcast likewise.
        noise_theta2, noise_theta1 : ndarray, optional
            With an encoder on that joint: added to the angle it samples, broadcast likewise.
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
        unsensed = [name for name in record
                    if name in MEASURED and MEASURED[name] not in self.encoders]
        angles = {"omega1": noise_theta1, "omega2": noise_theta2}
        unsensed += [f"noise_theta{speed[-1]}" for speed, noise in angles.items()
                     if noise is not None and speed not in self.encoders]
        if unsensed:
            raise ValueError(f"{unsensed}: no encoder measures that speed")
        n, plants, law = self.n, self.plants, self.law
        plants.reset()
        if law is not None:
            law.reset()
        sensing = []  # (speed, its encoder, the column of its angle, the angle's noise)
        for speed, encoder in self.encoders.items():
            encoder.reset()
            noise = angles[speed]
            sensing.append((speed, encoder, SENSED[speed],
                            None if noise is None else _schedule(noise, steps, n)))
        ref = _schedule(omega_ref, steps, n)
        tau = _schedule(tau_d2, steps, n)
        voltage = None if e_a is None and law is not None else _schedule(
            0.0 if e_a is None else e_a, steps, n)
        noise2 = None if noise_omega2 is None else _schedule(noise_omega2, steps, n)
        noise1 = None if noise_omega1 is None else _schedule(noise_omega1, steps, n)
        signals = {name: np.empty((steps + 1, n)) for name in record}
        states = [(signals[name], _STATE_INDEX[name]) for name in record
                  if name in _STATE_INDEX]
        command = signals.get("e_a")
        measured = [(signals[name], self.encoders[MEASURED[name]]) for name in record
                    if name in MEASURED]
        z = plants.z
        for out, index in states:
            out[0] = z[:, index]
        if command is not None:
            command[0] = e_a_start
        for out, _ in measured:
            out[0] = 0.0  # the encoder FMU's output before its first step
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
                omega1, omega2 = z[:, 1], z[:, 3]
                for speed, encoder, column, noise in sensing:  # the encoders sample first
                    theta = z[:, column] if noise is None else z[:, column] + noise[k]
                    estimate, refused = encoder.sample(theta)
                    for lane, reason in refused.items():
                        if live[lane]:
                            failed[lane] = (k, encoder.name, reason)
                            live[lane] = all_live = False
                    if speed == "omega1":
                        omega1 = estimate
                    else:
                        omega2 = estimate
                if noise2 is not None:
                    omega2 = omega2 + noise2[k]
                if noise1 is not None:
                    omega1 = omega1 + noise1[k]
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
            for out, encoder in measured:
                out[k + 1] = encoder.estimate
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


def _encoders(given: Mapping[str, EncoderLanes | Sequence[Mapping[str, float]]],
              controller: str | None, plants: PlantLanes, h: float) -> dict[str, EncoderLanes]:
    """The loop's encoders by the speed they measure, each with one lane per plant lane."""
    unknown = [speed for speed in given if speed not in SENSED]
    if unknown:
        raise ValueError(f"an encoder measures {', '.join(SENSED)}, not {unknown}")
    if given and controller is None:
        raise ValueError("encoders feed the controller: a loop without one has none")
    encoders = {}
    for speed, encoder in given.items():
        if not isinstance(encoder, EncoderLanes):
            encoder = EncoderLanes(list(encoder), h, name=f"enc{speed[-1]}")
        if plants.n > plants.lanes and encoder.n == plants.lanes:  # a single lane, run twice
            encoder = EncoderLanes(encoder.params * plants.n, encoder.h, encoder.name)
        if encoder.n != plants.n or encoder.h != h:
            raise ValueError(f"{encoder.name}: {encoder.n} lanes sampled every {encoder.h} s "
                             f"for {plants.n} lanes stepped every {h} s")
        encoders[speed] = encoder
    return encoders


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
