"""Sweep the chattering weight and draw the tracking-versus-chattering front on held-out scenarios."""

import copy
import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import _common  # noqa: E402

WEIGHTS = [0.0, 0.1, 0.3, 1.0, 3.0]

if __name__ == "__main__":
    base = _common.load()
    weights = WEIGHTS
    if "--quick" in sys.argv:
        base, weights = _common.quick(base), [0.0, 1.0]
    root = Path("runs/pareto_chattering")
    pts = []
    for w in weights:
        tc = copy.deepcopy(base)
        tc["cost"]["w_chatter"] = w
        tc["baseline"]["method"] = "none"
        run = _common.tune(tc, root / f"w_{w:g}")
        t = json.loads((run / "heldout.json").read_text())["tuned (gradient)"]
        pts.append((w, t["tracking"]["mean"], t["chatter"]["mean"]))
    fig, ax = plt.subplots(figsize=(5, 4))
    ax.plot([p[2] for p in pts], [p[1] for p in pts], "o-")
    for w, tr, ch in pts:
        ax.annotate(f"w={w:g}", (ch, tr), fontsize=8)
    ax.plot([1.0], [1.0], "k*", ms=10, label="paper gains")
    ax.set_xlabel("chattering (paper = 1)"), ax.set_ylabel("tracking cost (paper = 1)")
    ax.legend(), ax.grid(alpha=0.3)
    fig.savefig(root / "pareto.png", dpi=110, bbox_inches="tight")
    print(json.dumps(pts))
