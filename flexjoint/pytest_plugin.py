"""pytest plugin: scenario files that state requirements become test items.

Registered through the ``pytest11`` entry point, so installing flexjoint is enough:
``pytest scenarios/`` collects every scenario file (``*.toml`` with an ``[fmus]`` table) that
holds ``[[requirements]]`` and makes one test item per run x requirement, with ids such as
``scenarios/fig8_step.toml::fuzzy_pid::settling_time_s<=0.5``.  A failing item reports the
measured value against the bound.  ``--flexjoint-baseline DIR`` adds one item per run x
baseline signal, compared with ``DIR/<scenario>/<run>.csv`` (written by ``flexjoint test
--save-baseline DIR``).

The FMUs are built (when missing or outdated) once per session, into ``--flexjoint-fmu-dir``
(default ``fmus`` in the directory pytest was started from); each scenario runs once, on one
master for the session, when its first item runs.  A scenario file with a problem is a
collection error naming the file and key.
"""

from __future__ import annotations

import sys
import tomllib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from flexjoint.build import FMU_DIR
from flexjoint.errors import UserError

__all__ = ["ScenarioCheckFailed", "ScenarioFile"]


class ScenarioCheckFailed(Exception):
    """A requirement or baseline check that does not hold (carries its verdict)."""

    def __init__(self, verdict: Any) -> None:
        super().__init__(verdict.message())
        self.verdict = verdict


class _SessionState:
    """What the session shares: the FMU folder, one master, each scenario's runs."""

    def __init__(self, config: pytest.Config) -> None:
        fmu_dir = config.getoption("flexjoint_fmu_dir")
        start = Path(config.invocation_params.dir)
        self.fmu_dir = start / (fmu_dir if fmu_dir is not None else FMU_DIR)
        baseline = config.getoption("flexjoint_baseline")
        self.baseline_dir = start / baseline if baseline is not None else None
        self.built: set[str] = set()
        self.master: Any = None
        self.results: dict[Path, Any] = {}

    def prepare(self, path: Path) -> tuple[Any, Any]:
        """Load a scenario and check it against its FMUs (built once per session)."""
        from flexjoint.build import ensure_built
        from flexjoint.scenarios.checks import buildable_models, check_against_fmus
        from flexjoint.scenarios.schema import load_scenario

        scenario = load_scenario(path)
        missing = [m for m in buildable_models([scenario]) if m not in self.built]
        if missing:
            ensure_built(self.fmu_dir, missing)
            self.built.update(missing)
        infos, problems = check_against_fmus(scenario, self.fmu_dir)
        if problems:
            raise UserError("; ".join(problems))
        return scenario, infos

    def run(self, scenario: Any, infos: Any) -> dict[str, Any]:
        """The scenario's runs by name, simulated on the first call."""
        if scenario.source not in self.results:
            from flexjoint.cosim.master import Master
            from flexjoint.scenarios.runner import run_scenario

            if self.master is None:
                self.master = Master()
            try:
                results = run_scenario(scenario, infos, self.master)
            except UserError as exc:
                results = exc
            self.results[scenario.source] = results
        results = self.results[scenario.source]
        if isinstance(results, UserError):
            raise results
        return {r.run.name: r for r in results}

    def close(self) -> None:
        if self.master is not None:
            self.master.close()


_STATE = pytest.StashKey[_SessionState]()
_STATUS: list[int] = []
_HOSTED: list[bool] = []


def pytest_addoption(parser: pytest.Parser) -> None:
    """The plugin's options."""
    group = parser.getgroup("flexjoint", "flexjoint scenario tests")
    group.addoption("--flexjoint-baseline", metavar="DIR", default=None,
                    help="also compare each run's baseline signals with DIR/<scenario>/<run>.csv")
    group.addoption("--flexjoint-fmu-dir", metavar="DIR", default=None,
                    help="where the FMUs are, built when missing or outdated (default: fmus)")


def pytest_configure(config: pytest.Config) -> None:
    """Set up the session's state; when this process is the ``pytest`` command, end it
    without pythonfmu's faulty native teardown once it has hosted FMUs
    (:mod:`flexjoint.process_exit`)."""
    config.stash[_STATE] = _SessionState(config)
    if _is_the_pytest_command():
        from flexjoint.process_exit import exit_at_interpreter_exit

        exit_at_interpreter_exit(lambda: _STATUS[-1] if _STATUS and _HOSTED else None)


def pytest_sessionfinish(session: pytest.Session) -> None:
    """Keep the exit status for the end of the process."""
    _STATUS.append(int(session.exitstatus))


def pytest_unconfigure(config: pytest.Config) -> None:
    """Free the session's master."""
    state = config.stash.get(_STATE, None)
    if state is not None:
        if state.master is not None:
            _HOSTED.append(True)
        state.close()


def pytest_collect_file(file_path: Path, parent: pytest.Collector) -> pytest.Collector | None:
    """A scenario file with requirements (or, with ``--flexjoint-baseline``, a baseline)."""
    if file_path.suffix != ".toml":
        return None
    with_baseline = parent.config.getoption("flexjoint_baseline") is not None
    if not _holds_checks(file_path, with_baseline):
        return None
    return ScenarioFile.from_parent(parent, path=file_path)


def _holds_checks(path: Path, with_baseline: bool) -> bool:
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return False
    if "requirements" not in text and not (with_baseline and "baseline" in text):
        return False
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError:
        return "[[requirements]]" in text  # collected: the error names the file
    return isinstance(data.get("fmus"), dict) and (
        "requirements" in data or (with_baseline and "baseline" in data))


class ScenarioFile(pytest.File):
    """A scenario file: one collector per run, one item per check of that run."""

    def collect(self) -> Iterator[pytest.Collector]:
        state = self.config.stash[_STATE]
        try:
            scenario, infos = state.prepare(self.path)
            references = {}
            if state.baseline_dir is not None:
                from flexjoint.scenarios.baselines import load_baselines

                references = load_baselines(state.baseline_dir, scenario)
        except UserError as exc:
            raise self.CollectError(str(exc)) from None
        for run in scenario.runs:
            yield _RunNode.from_parent(self, name=run.name, scenario=scenario, infos=infos,
                                       references=references)


class _RunNode(pytest.Collector):
    """One run of a scenario."""

    def __init__(self, *, scenario: Any, infos: Any, references: Any, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.scenario, self.infos, self.references = scenario, infos, references

    def collect(self) -> Iterator[pytest.Item]:
        from flexjoint.scenarios.baselines import signals_of_run

        run = next(r for r in self.scenario.runs if r.name == self.name)
        for requirement in self.scenario.requirements:
            if run.name in requirement.runs:
                yield CheckItem.from_parent(self, name=requirement.name, check=requirement)
        if run.name in self.references:
            for signal in signals_of_run(self.scenario.baseline, run):
                yield CheckItem.from_parent(self, name=f"baseline {signal}", check=signal)


class CheckItem(pytest.Item):
    """One requirement, or one baseline signal, of one run."""

    def __init__(self, *, check: Any, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.check = check

    def runtest(self) -> None:
        state = self.config.stash[_STATE]
        node: _RunNode = self.parent
        result = state.run(node.scenario, node.infos)[node.name]
        if isinstance(self.check, str):
            from flexjoint.scenarios.baselines import compare

            verdict = compare(node.scenario, result, node.references[node.name], self.check)
        else:
            from flexjoint.scenarios.requirements import evaluate_requirement

            verdict = evaluate_requirement(node.scenario, self.check, result)
        self.user_properties.append(("measured", verdict.measured))
        self.user_properties.append(("bound", verdict.bound))
        if not verdict.passed:
            raise ScenarioCheckFailed(verdict)

    def repr_failure(self, excinfo: pytest.ExceptionInfo[BaseException],
                     style: Any = None) -> str:
        """Measured against bound, and the detail; a run's error as its one-line message."""
        error = excinfo.value
        if isinstance(error, ScenarioCheckFailed):
            verdict = error.verdict
            where = "baseline" if isinstance(self.check, str) else self.check.key
            lines = [f"measured {verdict.measured} against {verdict.bound}"]
            lines += [verdict.detail] if verdict.detail else []
            lines.append(f"({self.parent.scenario.source}: {where}, run {self.parent.name})")
            return "\n".join(lines)
        if isinstance(error, UserError):
            return str(error)
        return super().repr_failure(excinfo)

    def reportinfo(self) -> tuple[Path, int | None, str]:
        """The file and ``RUN: CHECK`` (the failure's heading); unlike the node id's tail, so
        that pytest shows the node id as it is (it would turn its dots into ``::``)."""
        return self.path, None, f"{self.parent.name}: {self.name}"


def _is_the_pytest_command() -> bool:
    program = Path(sys.argv[0])
    return program.name in ("pytest", "py.test") or (
        program.name == "__main__.py" and program.parent.name == "pytest")
