"""``flexjoint plot-rules``: what Table 1 does, as pictures.

Two PNG files: the surfaces of the defuzzified outputs ``y_Kp``, ``y_Ki``, ``y_Kd`` (eq. 22)
over the fuzzy inputs (deviation and its rate, the universe [-3, 3] of eq. 18), and the
membership functions of the seven sets (the paper's Fig. 7).  Both come from the one fuzzy
engine, ``controller_src.fuzzy``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from flexjoint.atomic import write_atomically
from flexjoint.fmu.controller.fuzzy import SET_NAMES, infer_grid, membership

__all__ = ["plot_rules"]

OUTPUT_LABELS = ("y_Kp (dKp / s_Kp)", "y_Ki (dKi / s_Ki)", "y_Kd (dKd / s_Kd)")


def plot_rules(out_dir: Path, resolution: int = 121) -> list[Path]:
    """Write ``rule_surfaces.png`` and ``membership.png`` into ``out_dir``; return the paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    return [_surfaces(out_dir / "rule_surfaces.png", resolution),
            _memberships(out_dir / "membership.png")]


def _surfaces(path: Path, resolution: int) -> Path:
    axis = np.linspace(-3.0, 3.0, resolution)
    x, y = np.meshgrid(axis, axis, indexing="ij")
    z = np.clip(infer_grid(x, y), -3.0, 3.0)  # rounding can put a value 1 ulp past +-3
    fig = Figure(figsize=(15, 4.6))
    for k, label in enumerate(OUTPUT_LABELS):
        ax = fig.add_subplot(1, 3, k + 1)
        filled = ax.contourf(y, x, z[..., k], levels=np.linspace(-3, 3, 25), cmap="coolwarm")
        ax.contour(y, x, z[..., k], levels=np.arange(-3, 4), colors="k", linewidths=0.5)
        fig.colorbar(filled, ax=ax, ticks=np.arange(-3, 4))
        ax.set_xlabel("rate of the deviation, dd (Table 1 columns)")
        ax.set_ylabel("speed deviation, d (Table 1 rows)")
        ax.set_title(label)
        ax.set_aspect("equal")
    fig.suptitle("Table 1 through the centre-average defuzzifier (eq. 22): "
                 "the increments on the universe [-3, 3]")
    return _save(fig, path)


def _memberships(path: Path) -> Path:
    x = np.linspace(-4.0, 4.0, 801)
    mu = membership(x)
    fig = Figure(figsize=(8, 4))
    ax = fig.add_subplot(1, 1, 1)
    for k, name in enumerate(SET_NAMES):
        ax.plot(x, mu[:, k], label=name, linestyle="--" if k in (0, 6) else "-")
    ax.axvspan(-4, -3, color="0.92")
    ax.axvspan(3, 4, color="0.92")
    ax.set_xlabel("universe of discourse (eq. 18); inputs are clipped to [-3, 3]")
    ax.set_ylabel("membership")
    ax.set_title("Membership functions: triangles NM..PM, Gaussians NB and PB (Fig. 7)")
    ax.legend(ncol=7, loc="upper center", fontsize="small")
    ax.set_ylim(0, 1.15)
    ax.grid(alpha=0.3)
    return _save(fig, path)


def _save(fig: Figure, path: Path) -> Path:
    """Write the figure atomically: a temporary name first, then rename."""
    return write_atomically(path, lambda partial: fig.savefig(
        partial, format="png", dpi=110, bbox_inches="tight"))
