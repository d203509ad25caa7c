"""Two tiny FMUs of known behaviour, built with pythonfmu directly, to test the master.

``Integrator``: input ``u``, output ``x``, parameter ``x0``; ``x`` starts at ``x0`` and each
step does ``x <- x + h*u`` (forward Euler: exact for an input held over the step).
``Gain``: input ``u``, output ``y``, parameter ``g``; ``y = g*u``, computed when
initialization ends and at the start of each step from the input it was given (a
sample-and-hold block, like the controllers).
"""

from __future__ import annotations

from pathlib import Path

from flexjoint.build import build_script_fmu

INTEGRATOR = '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class Integrator(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.x = 0.0
        self.x0 = 1.0
        self.register_variable(Real("u", causality=Fmi2Causality.input,
                                    variability=Fmi2Variability.continuous))
        self.register_variable(Real("x", causality=Fmi2Causality.output,
                                    variability=Fmi2Variability.continuous))
        self.register_variable(Real("x0", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed))

    def exit_initialization_mode(self):
        self.x = self.x0

    def do_step(self, current_time, step_size):
        self.x = self.x + step_size * self.u
        return True
'''

GAIN = '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class Gain(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.y = 0.0
        self.g = 1.0
        self.register_variable(Real("u", causality=Fmi2Causality.input,
                                    variability=Fmi2Variability.continuous))
        self.register_variable(Real("y", causality=Fmi2Causality.output,
                                    variability=Fmi2Variability.continuous))
        self.register_variable(Real("g", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed))

    def exit_initialization_mode(self):
        self.y = self.g * self.u

    def do_step(self, current_time, step_size):
        self.y = self.g * self.u
        return True
'''


def build_toy_fmus(out_dir: Path) -> dict[str, Path]:
    """Build ``Integrator.fmu`` and ``Gain.fmu`` into ``out_dir``; return their paths."""
    return {name: build_script_fmu(source, name, out_dir)
            for name, source in (("Integrator", INTEGRATOR), ("Gain", GAIN))}
