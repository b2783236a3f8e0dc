"""Tune ITSMC, LSMC, TSMC and the cascaded PID with the same budget (the default config, each
controller's own gains), then redraw the paper's comparison with the tuned gains of each:
runs/fair_comparison/ holds one tuning run per controller, fair_comparison.md (the held-out rows
side by side) and compare_tuned/ (the paper experiment's table and figures, tuned gains). ASTLSMC
starts from tuning/lsmc_start.toml, since its printed gains diverge; the PID from the `pid`
preset's gains. A controller whose tuning cannot run is reported with the reason and drawn with
its starting gains."""

import copy
import json
import sys
from pathlib import Path

import _common

from jaxsmc import plots
from jaxsmc.io import atomic_write, write_json
from jaxsmc.sim import config
from jaxsmc.sim.gains_file import apply_gains_file
from jaxsmc.workflows import experiment

# starting gains other than the printed ones (the printed ASTLSMC gains diverge everywhere)
START = {"lsmc": _common.HERE / "lsmc_start.toml"}
# name: (preset, surface or "" for the preset's controller, tuned gains, label)
CONTROLLERS = {
    "itsmc": ("paper", "itsmc", ["lam1", "lam2", "gam1", "gam2", "eps", "tau"], "ASTITSMC"),
    "lsmc": ("paper", "lsmc", ["rho", "eps", "tau"], "ASTLSMC"),
    "tsmc": ("paper", "tsmc", ["beta", "lam_t", "eps", "tau"], "ASTTSMC"),
    "pid": ("pid", "", ["kp", "kv", "ki", "kd"], "cascaded PID"),
}


def _row(label, r):
    f = lambda v: "—" if v is None else f"{v:.3f}"  # noqa: E731
    return (
        f"| {label} | {f(r['tracking_itae']['mean'])} | {f(r['tracking_ise']['mean'])} | "
        f"{f(r['chatter']['mean'])} | {f(r['effort']['mean'])} | {f(r['conv_time']['mean'])} | "
        f"{r['failure_rate']:.1%} |"
    )


if __name__ == "__main__":
    base = _common.load()
    if "--quick" in sys.argv:
        base = _common.quick(base)
    root = Path("runs/fair_comparison")
    rows, drawn = {}, {}
    lines = [
        "# Fair comparison: every controller tuned with the same budget",
        "",
        "Held-out `test` scenarios, exact controller; each controller's numbers are normalised "
        "by its own starting gains (= 1.000): the paper's, except ASTLSMC's "
        "(tuning/lsmc_start.toml: the printed ones diverge) and the PID's (the `pid` preset).",
        "",
        "| controller, gains | tracking ITAE | tracking ISE | chattering | effort | "
        "conv. time (s) | failure rate |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, (preset, surface, params, label) in CONTROLLERS.items():
        tc = copy.deepcopy(base)
        tc["base"]["preset"], tc["base"]["surface"] = preset, surface
        tc["tune"] = {"params": params, "bounds": {}}
        if name in START:
            tc["base"]["gains"] = str(START[name])
        raw = config.load(
            preset,
            surface=surface or None,
            overrides=tc["base"]["set"],
            gains_file=tc["base"].get("gains") or None,
        )
        try:
            run = _common.tune(tc, root / name)
        except _common.TuneFailed as err:  # e.g. starting gains that diverge everywhere
            rows[name] = {"failed": str(err)}
            lines.append(f"| {label} | not tuned: {err} | | | | | |")
            drawn[f"{label} (not tuned)"] = experiment.run(raw)
            continue
        rows[name] = json.loads((run / "heldout.json").read_text())
        for gains, r in rows[name].items():
            lines.append(_row(f"{label}, {gains}", r))
        drawn[f"{label} (tuned)"] = experiment.run(config.validate(apply_gains_file(raw, run / "gains.toml")))
    out = root / "compare_tuned"
    paths = experiment.write_tables(drawn, out, raw["sim"]["T"])
    first = next(iter(drawn.values()))
    paths += plots.figures(drawn, {"t": first["t"], "r": first["r"]}, out)
    paths.append(write_json(root / "fair_comparison.json", rows))
    paths.append(atomic_write(root / "fair_comparison.md", "\n".join(lines) + "\n"))
    print("\n".join(lines))
    print("wrote", *map(str, paths), sep="\n  ")
