"""Figures of an attack: the worst cost found against the rollouts spent (and the seconds), per
method; the worst scenarios' trajectories are :func:`jaxsmc.plots.replay_figure`'s."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt  # noqa: E402, I001

from .. import plots as _plots  # noqa: F401  (selects the Agg backend first)


def cost_vs_budget(history: list[dict], cost: str, out: str | Path, name: str = "fig_cost_vs_budget.png"):
    """Worst cost found against rollouts (left) and seconds (right), one line per method."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for method in dict.fromkeys(r["method"] for r in history):
        rows = [r for r in history if r["method"] == method]
        for ax, key in zip(axes, ("rollouts", "seconds")):
            ax.plot([r[key] for r in rows], [r["worst"] for r in rows], marker=".", label=method)
    for ax, lab in zip(axes, ("scenario-rollouts", "seconds of search (compilation excluded)")):
        ax.set_xlabel(lab)
        ax.set_ylabel(f"worst {cost} found")
        ax.set_xscale("log")
        ax.grid(alpha=0.3)
    axes[0].legend()
    return _plots._save(fig, Path(out) / name)
