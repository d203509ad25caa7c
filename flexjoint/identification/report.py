"""The identification's report: a table, the identifiability statement, the TOML file, plots.

The TOML file is a parameter file (``[FlexibleJointPlant]`` with the five
estimates, and the known parameters that differ from the defaults), so ``flexjoint build
--params`` bakes it into the plant FMU; :func:`parameter_problems` applies the build's own
check (``flexjoint.fmu.plant.parameters.validate``) first, and :func:`write_parameter_file`
writes no file that fails it.  The report (estimates, standard errors, RMS errors against
the noise and the verdict, correlations, what the data determine) heads it as comments: the
build accepts only tables named after FMUs.  The plots follow Figs. 4 and 5 of the paper:
measured and model speed of each joint, and the error.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from flexjoint.atomic import write_folder_atomically, write_text_atomically
from flexjoint.fmu.plant.parameters import DEFAULTS, validate
from flexjoint.identification.fit import EARLY, KNOWN_ERROR, Identification
from flexjoint.identification.model import PRIORS, SPEEDS, UNKNOWN, UNKNOWN_UNITS
from flexjoint.identification.verdict import LIMIT
from flexjoint.params import format_toml

__all__ = ["CORRELATED", "combination", "format_report", "format_verdict", "identifiability",
           "parameter_problems", "parameter_tables", "plot_fit", "write_parameter_file"]

CORRELATED = 0.95
"""|correlation| above which two estimates count as hardly separable."""
POOR = 0.10
"""Relative standard error above which an estimate counts as poorly determined."""
_START_HEAVY = 3.0
"""An estimate whose standard error grows this much without the start rests on the start."""
_AMPLIFIED = 5.0
"""An estimate that moves this many times the error of a known parameter depends on it."""


def _levels(e_a: np.ndarray) -> list[float]:
    """The distinct voltages held in a record, in order of appearance."""
    seen: list[float] = []
    for value in e_a.tolist():
        if value not in seen:
            seen.append(value)
    return seen


def _all_levels(ident: Identification) -> list[float]:
    """The distinct voltages of all the records."""
    return sorted({v for record in ident.records for v in _levels(record.e_a)})


def _relative(value: float, scale: float) -> float:
    """``value / |scale|`` (inf where the scale is 0)."""
    return abs(value) / abs(scale) if scale != 0 else math.inf


def identifiability(ident: Identification) -> list[str]:
    """Plain statements of what the data do not determine well, one line each.

    Parameters
    ----------
    ident : Identification
        The result.

    Returns
    -------
    list of str
        Empty when every estimate is well determined and no two are confounded.
    """
    est, std, corr = ident.fit.estimates, ident.fit.std_errors, ident.fit.correlation
    lines = []
    for a in range(len(UNKNOWN)):
        for b in range(a + 1, len(UNKNOWN)):
            rho = corr[a, b]
            if math.isfinite(rho) and abs(rho) > CORRELATED:
                lines.append(f"{UNKNOWN[a]} and {UNKNOWN[b]} are hardly separable: their "
                             f"estimates correlate at {rho:+.4f}")
    for name in UNKNOWN:
        rel = _relative(std[name], est[name])
        late = _relative(ident.late_std_errors[name], est[name])
        if name in ident.fit.at_bound:
            lines.append(f"{name} = {est[name]:g} {UNKNOWN_UNITS[name]} sits on its bound "
                         f"({name} >= 0): the fit pushed it there, the data do not determine "
                         f"it (standard error as if free {std[name]:.3g} "
                         f"{UNKNOWN_UNITS[name]})")
            continue
        if rel > 1.0:
            lines.append(f"{name} is not identifiable from these data: standard error "
                         f"{100 * rel:.0f} % of the estimate")
        elif rel > POOR:
            lines.append(f"{name} is poorly determined: standard error {100 * rel:.1f} %")
        if math.isfinite(late) and late > _START_HEAVY * max(rel, 1e-300) and late > 0.01:
            lines.append(f"{name} rests on the first {EARLY:g} s (the start-up transient): "
                         f"its standard error is {100 * rel:.3g} % with it, {100 * late:.3g} % "
                         "without it; it then depends on the known motor and inertia data "
                         "being exact")
    for name in UNKNOWN:
        if name in ident.fit.at_bound or est[name] == 0.0:
            continue  # at its bound: relative changes mean nothing
        worst = max(ident.sensitivity, key=lambda k: abs(ident.sensitivity[k][name]))
        change = ident.sensitivity[worst][name]
        if abs(change) > _AMPLIFIED * KNOWN_ERROR:
            lines.append(f"{name} depends strongly on the known data: {100 * KNOWN_ERROR:g} % "
                         f"more {worst} moves it by {100 * change:+.3g} %")
    c1, f1 = UNKNOWN.index("C1"), UNKNOWN.index("f1")
    if abs(corr[c1, f1]) > CORRELATED and len(_all_levels(ident)) < 3:
        lines.append("at one constant voltage the data fix mainly f1 + C1 * omega1 (the "
                     "steady torque balance); a test through several voltages, or records "
                     "at several voltages fitted together, separates C1 from f1 (flexjoint "
                     "experiment --levels 8 15 22)")
    lines += combination(ident)
    return lines


def combination(ident: Identification) -> list[str]:
    """What several records determine together that none determines alone, one line each.

    Parameters
    ----------
    ident : Identification
        The result.

    Returns
    -------
    list of str
        Empty for one record.
    """
    if len(ident.records) < 2:
        return []
    est, std = ident.fit.estimates, ident.fit.std_errors
    lines = []
    for name in UNKNOWN:
        if name in ident.fit.at_bound:
            continue
        alone = [_relative(a[name], est[name]) for a in ident.alone_std_errors]
        together = _relative(std[name], est[name])
        if together <= POOR and min(alone) > POOR:
            shares = ", ".join(f"{100 * a:.3g} %" for a in alone)
            lines.append(f"{name} is determined by the records together (standard error "
                         f"{100 * together:.3g} %), by none alone ({shares})")
        elif together < 0.2 * min(alone):
            lines.append(f"{name}: the records together cut its standard error "
                         f"{min(alone) / together:.3g}-fold below the best record alone")
    return lines


def format_report(ident: Identification, seconds: float | None = None) -> str:
    """The report as text: data, table of both methods, RMS errors and the verdict,
    correlations, statements.

    Parameters
    ----------
    ident : Identification
        The result.
    seconds : float, optional
        The identification's run time, printed when given.

    Returns
    -------
    str
    """
    fit = ident.fit
    status = "converged" if fit.converged else "DID NOT CONVERGE"
    timing = f", {seconds:.1f} s" if seconds is not None else ""
    lines = []
    for record in ident.records:
        levels = ", ".join(f"{v:g}" for v in _levels(record.e_a))
        lines.append(f"data: {record.source}: {len(record.time)} samples every "
                     f"{record.step * 1e3:g} ms ({record.time[-1] - record.time[0]:g} s); "
                     f"e_a levels [V]: {levels}; columns: {', '.join(record.columns)}")
    lines += [
        (f"speeds: {ident.speeds}, {SPEEDS[ident.speeds]}; smoothing: moving average of "
         f"{ident.smooth}; the model's speeds are measured the same way"),
        "",
        *_table(ident),
        "",
        *_rms_lines(ident),
        (f"output-error fit: {status} ({fit.message}); {fit.simulations} simulations "
         f"({ident.simulations} with the sensitivity to the known parameters){timing}"),
        "",
        *format_verdict(ident),
        "",
        "correlation of the estimates (output-error fit):",
    ]
    lines += _correlation_table(fit.correlation)
    if ident.alone_std_errors:
        lines += ["", ("relative standard error of each estimate, each record alone and "
                       "together [%]:")]
        lines += _combination_table(ident)
    lines += ["", (f"change of the estimates [%] when a known parameter is "
                   f"{100 * KNOWN_ERROR:g} % higher (linearised refit):")]
    lines += _sensitivity_table(ident.sensitivity)
    statements = identifiability(ident)
    lines += ["", "identifiability:"] + [f"- {s}" for s in statements or
                                         ["every estimate is well determined"]]
    return "\n".join(lines)


def _rms_lines(ident: Identification) -> list[str]:
    """The RMS tracking errors, per record, with the noise level of their residuals."""
    several = len(ident.records) > 1
    lines = []
    for i, record in enumerate(ident.records):
        rms = ident.fit.rms[i]
        where = f" {record.source}" if several else ""
        lines.append(f"RMS tracking error{where}: omega1 {rms[0]:.6g} rad/s, omega2 "
                     f"{rms[1]:.6g} rad/s (output-error fit)")
    return lines


def format_verdict(ident: Identification) -> list[str]:
    """The verdict as lines of text: each speed's RMS error against its noise, the verdict,
    and when the model does not reproduce the data, the likely causes.

    Parameters
    ----------
    ident : Identification
        The result.

    Returns
    -------
    list of str
    """
    verdict = ident.verdict
    lines = [(f"RMS error against the noise level the residuals show (limit: {LIMIT:g} "
              "times that level, or the numerical floor for noise-free data):")]
    for s in verdict.speeds:
        mark = "ok" if s.reproduced else "NOT REPRODUCED"
        lines.append(f"  {s.source} {s.speed}: RMS {s.rms:.3g} rad/s, noise {s.noise:.3g} "
                     f"rad/s, floor {s.floor:.3g} rad/s: {s.ratio:.3g} times, limit "
                     f"{s.limit:.3g} rad/s: {mark}")
    if verdict.reproduces:
        lines.append("verdict: the model reproduces the data (every RMS error within what "
                     "the noise explains)")
        return lines
    worst = max(verdict.speeds, key=lambda s: s.ratio)
    lines.append(f"verdict: the model does NOT reproduce the data: the RMS error of "
                 f"{worst.speed} in {worst.source} is {worst.ratio:.3g} times what its noise "
                 f"explains ({100 * worst.start_share:.0f} % of its square in the first "
                 f"{EARLY:g} s); the estimates do not describe the plant")
    lines.append("likely causes, the likeliest first:")
    lines += [f"- {cause}" for cause in verdict.causes]
    return lines


def _combination_table(ident: Identification) -> list[str]:
    """Rows: unknowns; columns: each record alone, then together."""
    est = ident.fit.estimates
    names = [f"record {i + 1}" for i in range(len(ident.records))] + ["together"]
    rows = ["      " + "".join(f"{name:>12}" for name in names)]
    for name in UNKNOWN:
        values = [a[name] for a in ident.alone_std_errors] + [ident.fit.std_errors[name]]
        rows.append(f"{name:6}" + "".join(f"{100 * _relative(v, est[name]):12.3g}"
                                          for v in values))
    rows += [f"  record {i + 1}: {record.source}" for i, record in enumerate(ident.records)]
    return rows


def _table(ident: Identification) -> list[str]:
    """Rows: prior, RLS estimate and its SE, fit estimate, its SE, relative SE, SE without
    the start-up."""
    head = (f"{'':4}{'unit':>10} {'prior':>10} {'RLS (13-14)':>13} {'+-':>9} "
            f"{'output-error':>13} {'std error':>10} {'rel. SE':>9} {'(w/o start)':>12}")
    rows = [head]
    fit = ident.fit
    for name in UNKNOWN:
        est, std = fit.estimates[name], fit.std_errors[name]
        late = _relative(ident.late_std_errors[name], est)
        rows.append(f"{name:4}{UNKNOWN_UNITS[name]:>10} {PRIORS[name]:10.4g} "
                    f"{ident.rls.estimates[name]:13.6g} {ident.rls.std_errors[name]:9.2g} "
                    f"{_estimate(est, name in fit.at_bound)} {std:10.3g} "
                    f"{100 * _relative(std, est):8.3g}% "
                    f"{100 * late:11.3g}%")
    return rows


def _estimate(value: float, at_bound: bool) -> str:
    """An estimate in the table's column, marked when it sits on its bound."""
    return f"{f'{value:g} (bound)':>13}" if at_bound else f"{value:13.6g}"


def _correlation_table(corr: np.ndarray) -> list[str]:
    """The correlation matrix with parameter names."""
    rows = ["      " + "".join(f"{name:>9}" for name in UNKNOWN)]
    for name, row in zip(UNKNOWN, corr, strict=True):
        rows.append(f"{name:6}" + "".join(f"{value:9.4f}" for value in row))
    return rows


def _sensitivity_table(sensitivity: dict[str, dict[str, float]]) -> list[str]:
    """Rows: unknowns; columns: known parameters; entries in percent."""
    names = list(sensitivity)
    rows = ["      " + "".join(f"{name:>10}" for name in names)]
    for unknown in UNKNOWN:
        rows.append(f"{unknown:6}" + "".join(f"{100 * sensitivity[k][unknown]:10.3g}"
                                             for k in names))
    return rows


def parameter_tables(ident: Identification) -> dict[str, dict[str, float]]:
    """The parameter file's tables: the estimates and the known values that are not defaults.

    Parameters
    ----------
    ident : Identification
        The result.

    Returns
    -------
    dict
        ``{"FlexibleJointPlant": {name: value}}``.
    """
    known = {k: v for k, v in ident.known.items() if v != DEFAULTS[k].value}
    return {"FlexibleJointPlant": {**known, **ident.fit.estimates}}


def parameter_problems(ident: Identification) -> list[str]:
    """What ``flexjoint build`` would refuse in the parameter file (its own check).

    Parameters
    ----------
    ident : Identification
        The result.

    Returns
    -------
    list of str
        ``flexjoint.fmu.plant.parameters.validate`` on the whole parameter set; empty when
        the build accepts it.
    """
    return validate({**ident.known, **ident.fit.estimates})


def write_parameter_file(path: Path, ident: Identification, report: str) -> Path:
    """Write the TOML parameter file (the report as comments above it), atomically.

    Parameters
    ----------
    path : Path
        The file; its folder is created.
    ident : Identification
        A converged result.
    report : str
        The text of :func:`format_report`.

    Returns
    -------
    Path

    Raises
    ------
    ValueError
        When :func:`parameter_problems` finds a value the build refuses (nothing written).
    """
    problems = parameter_problems(ident)
    if problems:
        raise ValueError("; ".join(problems))
    header = ("Parameters identified by flexjoint identify (output-error fit; the report "
              "follows).\n\n" + report + "\n")
    return write_text_atomically(path, format_toml(parameter_tables(ident), header=header))


def plot_fit(folder: Path, ident: Identification, overwrite: bool = False) -> list[Path]:
    """Figs. 4 and 5: measured and model speed of each joint (a) and the error (b), as PNG.

    Parameters
    ----------
    folder : Path
        The folder to write ``fig4_joint1.png`` and ``fig5_joint2.png`` into, as
        :func:`flexjoint.atomic.write_folder_atomically` writes a folder.
    ident : Identification
        The result.
    overwrite : bool
        Write even when the folder holds files the tool did not write (beside them).

    Returns
    -------
    list of Path
    """
    folder = Path(folder)
    names = write_folder_atomically(folder, lambda staging: _draw_fit(staging, ident),
                                    overwrite=overwrite)
    return [folder / name for name in names]


def _draw_fit(folder: Path, ident: Identification) -> list[str]:
    from matplotlib.figure import Figure

    several = len(ident.records) > 1
    names = []
    for j, (name, label) in enumerate((("fig4_joint1", "joint I"), ("fig5_joint2", "joint II"))):
        fig = Figure(figsize=(8, 6), layout="constrained")
        top, bottom = fig.subplots(2, 1, sharex=True)
        for i, (rec, model) in enumerate(zip(ident.records, ident.fit.model_speeds,
                                             strict=True)):
            tag = f" {i + 1}" if several else ""
            top.plot(rec.time, rec.speeds[:, j], label=f"measured{tag}", lw=1.0)
            top.plot(rec.time, model[:, j], "--", label=f"model (fit){tag}", lw=1.0)
            bottom.plot(rec.time, model[:, j] - rec.speeds[:, j], lw=0.8)
        rms = ", ".join(f"{ident.fit.rms[i][j]:.3g}" for i in range(len(ident.records)))
        top.set_ylabel(f"speed of {label} [rad/s]")
        top.set_title(f"(a) tracking, {label}; RMS error {rms} rad/s")
        top.legend()
        bottom.set_ylabel("model - measured [rad/s]")
        bottom.set_xlabel("time [s]")
        bottom.set_title("(b) tracking error")
        names.append(f"{name}.png")
        fig.savefig(folder / names[-1], format="png", dpi=110)
    return names
