"""A trivial pass-through pythonfmu FMU, built in the benchmark's own run as its baseline.

``PassThrough`` copies its inputs ``u0..u(n-1)`` to its outputs ``y0..y(m-1)`` (the last
input repeats) in ``do_step``: the cost of pythonfmu and fmpy with no model behind them.
"""

from __future__ import annotations

from pathlib import Path

TEMPLATE = '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class {name}(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for k in range({inputs}):
            setattr(self, f"u{{k}}", 0.0)
            self.register_variable(Real(f"u{{k}}", causality=Fmi2Causality.input,
                                        variability=Fmi2Variability.continuous))
        for k in range({outputs}):
            setattr(self, f"y{{k}}", 0.0)
            self.register_variable(Real(f"y{{k}}", causality=Fmi2Causality.output,
                                        variability=Fmi2Variability.continuous))

    def do_step(self, current_time, step_size):
        for k in range({outputs}):
            setattr(self, f"y{{k}}", getattr(self, f"u{{min(k, {inputs} - 1)}}"))
        return True
'''


def build_passthrough(out_dir: Path, inputs: int, outputs: int,
                      name: str = "PassThrough") -> Path:
    """Build ``out_dir/<name>.fmu`` with ``inputs`` inputs and ``outputs`` outputs."""
    from flexjoint.build import build_script_fmu

    source = TEMPLATE.format(name=name, inputs=inputs, outputs=outputs)
    return build_script_fmu(source, name, out_dir)


def fmu_step_cost(path: Path, inputs: dict[str, float], outputs: list[str], h: float = 0.005,
                  steps: int = 2000, repeats: int = 5) -> float:
    """Seconds per co-simulation step through fmpy, as a master makes it.

    One step is ``setReal`` of ``inputs``, ``doStep``, ``getReal`` of ``outputs``; the figure
    is the best over ``repeats`` fresh instances of ``steps`` steps each.
    """
    import timeit

    from flexjoint.cosim.fmi_host import ExtractedFmu

    with ExtractedFmu(path) as fmu:
        best = float("inf")
        for _ in range(repeats):
            inst = fmu.instantiate("bench")
            inst.initialize()
            cycle = _cycle(inst.slave, inst.refs(list(inputs)), list(inputs.values()),
                           inst.refs(outputs), h)
            best = min(best, timeit.timeit(cycle, number=steps) / steps)
            inst.free()
    return best


def _cycle(slave, in_refs: list[int], values: list[float], out_refs: list[int], h: float):
    clock = [0.0]

    def cycle() -> None:
        slave.setReal(in_refs, values)
        slave.doStep(clock[0], h)
        slave.getReal(out_refs)
        clock[0] += h

    return cycle
