"""Tune ITSMC, LSMC and TSMC with the same budget, then redraw the paper's comparison with the
tuned gains of each (figures and table in runs/fair_comparison/compare_tuned)."""

import copy
import json
import subprocess
import sys
from pathlib import Path

import _common

SURFACE_PARAMS = {
    "itsmc": ["lam1", "lam2", "gam1", "gam2", "eps", "tau"],
    "lsmc": ["rho", "eps", "tau"],
    "tsmc": ["beta", "lam_t", "eps", "tau"],
}

if __name__ == "__main__":
    base = _common.load()
    if "--quick" in sys.argv:
        base = _common.quick(base)
    root = Path("runs/fair_comparison")
    rows = {}
    for surface, params in SURFACE_PARAMS.items():
        tc = copy.deepcopy(base)
        tc["base"]["surface"] = surface
        tc["tune"] = {"params": params, "bounds": {}}
        run = _common.tune(tc, root / surface)
        rows[surface] = json.loads((run / "heldout.json").read_text())
        out = root / "compare_tuned" / surface
        subprocess.run([sys.executable, "-m", "jaxsmc.cli", "simulate", "--surface", surface,
                        "--gains", str(run / "gains.toml"), "--out", str(out)], check=True)
    print(json.dumps(rows, indent=2))
