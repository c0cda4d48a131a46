"""Learning curves of training runs: held-out mean return and success rate versus env steps."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

import numpy as np

from learning.policy import checked_file


def learning_curves(runs: dict[str, str | Path], path: str | Path, title: str = "",
                    baseline: dict | None = None) -> str:
    """A PNG at ``path`` of the held-out mean return and success rate versus env steps of the
    training runs ``{label: run folder}`` (their ``evaluations.json``): each run thin, their
    mean and min-max spread over the runs bold, on the steps all of them reached; ``baseline``
    (:func:`learning.rollouts.summarize` of the zero action on the same held-out seeds) a dashed level."""
    import matplotlib
    matplotlib.use("Agg")       # headless, chosen at the first plot rather than at import
    import matplotlib.pyplot as plt

    curves = {}
    for label, folder in runs.items():
        f = Path(folder) / "evaluations.json"
        rows = json.loads(checked_file(f, "evaluations.json").read_text())
        curves[label] = {k: np.array([r[k] for r in rows], dtype=float) for k in ("steps", "mean_return",
                                                                                    "success_rate")}
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ax, key, name in ((axes[0], "mean_return", "held-out mean return"),
                          (axes[1], "success_rate", "held-out success (no fall)")):
        for label, c in curves.items():
            ax.plot(c["steps"], c[key], lw=0.8, alpha=0.6, label=label)
        if len(curves) > 1:
            top = min(c["steps"][-1] for c in curves.values())
            grid = np.unique(np.concatenate([c["steps"][c["steps"] <= top] for c in curves.values()]))
            ys = np.array([np.interp(grid, c["steps"], c[key]) for c in curves.values()])
            ax.plot(grid, ys.mean(axis=0), "k", lw=2, label="mean")
            ax.fill_between(grid, ys.min(axis=0), ys.max(axis=0), color="k", alpha=0.15, label="min-max")
        if baseline is not None:
            ax.axhline(baseline[key], color="r", ls="--", lw=1, label="zero action (planner alone)")
        ax.set_xlabel("env steps")
        ax.set_ylabel(name)
        ax.legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.NamedTemporaryFile(dir=path.parent, suffix=".png", delete=False) as tmp:
        fig.savefig(tmp.name, dpi=100)
    Path(tmp.name).replace(path)
    plt.close(fig)
    return str(path)
