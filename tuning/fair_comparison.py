"""Tune ITSMC, LSMC and TSMC with the same budget (the default config, each surface's own gains),
then redraw the paper's comparison with the tuned gains of each: runs/fair_comparison/ holds one
tuning run per surface, fair_comparison.md (the held-out rows side by side) and compare_tuned/
(the paper experiment's table and figures, tuned gains). ASTLSMC starts from
tuning/lsmc_start.toml, since its printed gains diverge. A surface whose tuning cannot run is
reported with the reason and drawn with its starting gains."""

import copy
import json
import sys
from pathlib import Path

import _common

from jaxsmc import config, experiment, plots
from jaxsmc.io import atomic_write, write_json

# starting gains other than the printed ones (the printed ASTLSMC gains diverge everywhere)
START = {"lsmc": _common.HERE / "lsmc_start.toml"}
SURFACE_PARAMS = {
    "itsmc": ["lam1", "lam2", "gam1", "gam2", "eps", "tau"],
    "lsmc": ["rho", "eps", "tau"],
    "tsmc": ["beta", "lam_t", "eps", "tau"],
}


def _row(label, r):
    f = lambda v: "—" if v is None else f"{v:.3f}"  # noqa: E731
    return (f"| {label} | {f(r['tracking_itae']['mean'])} | {f(r['tracking_ise']['mean'])} | "
            f"{f(r['chatter']['mean'])} | {f(r['effort']['mean'])} | {f(r['conv_time']['mean'])} | "
            f"{r['failure_rate']:.1%} |")


if __name__ == "__main__":
    base = _common.load()
    if "--quick" in sys.argv:
        base = _common.quick(base)
    root = Path("runs/fair_comparison")
    rows, drawn = {}, {}
    lines = ["# Fair comparison: every surface tuned with the same budget", "",
             "Held-out `test` scenarios, exact controller; each surface's numbers are normalised by "
             "its own starting gains (= 1.000): the paper's, except ASTLSMC's (tuning/lsmc_start.toml: "
             "the printed ones diverge).", "",
             "| surface, gains | tracking ITAE | tracking ISE | chattering | effort | conv. time (s) "
             "| failure rate |", "|---|---|---|---|---|---|---|"]
    for surface, params in SURFACE_PARAMS.items():
        tc = copy.deepcopy(base)
        tc["base"]["surface"] = surface
        tc["tune"] = {"params": params, "bounds": {}}
        if surface in START:
            tc["base"]["gains"] = str(START[surface])
        raw = config.load(tc["base"]["preset"], surface=surface, overrides=tc["base"]["set"],
                          gains_file=tc["base"].get("gains") or None)
        label = experiment.SURFACE_LABELS[surface]
        try:
            run = _common.tune(tc, root / surface)
        except _common.TuneFailed as err:   # e.g. starting gains that diverge everywhere
            rows[surface] = {"failed": str(err)}
            lines.append(f"| {label} | not tuned: {err} | | | | | |")
            drawn[f"{label} (not tuned)"] = experiment.run(raw)
            continue
        rows[surface] = json.loads((run / "heldout.json").read_text())
        for name, r in rows[surface].items():
            lines.append(_row(f"{label}, {name}", r))
        drawn[f"{label} (tuned)"] = experiment.run(config.validate(config.apply_gains_file(
            raw, run / "gains.toml")))
    out = root / "compare_tuned"
    paths = experiment.write_tables(drawn, out, raw["sim"]["T"])
    first = next(iter(drawn.values()))
    paths += plots.figures(drawn, {"t": first["t"], "r": first["r"]}, out)
    paths.append(write_json(root / "fair_comparison.json", rows))
    paths.append(atomic_write(root / "fair_comparison.md", "\n".join(lines) + "\n"))
    print("\n".join(lines))
    print("wrote", *map(str, paths), sep="\n  ")
