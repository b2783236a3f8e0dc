"""Nominal against robust tuning: the default tuning shrunk, run with ``robust.mode`` none, cvar
and minmax (pool attacked in ``robust_set.toml``); each result (and the paper gains) evaluated on
held-out ``test`` scenarios (mean tracking, chattering, total cost; paper = 1) and by a fresh
gradient attack in the same set (worst ITAE, another seed than the min-max pool's). Writes
``table.md`` and ``results.json`` into ``--out``.

    python tuning/robust_compare.py --out runs/robust [--modes none cvar minmax] [--quick]
"""

from __future__ import annotations

import argparse
import copy
import json
import sys
from pathlib import Path

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE))


def small(tc: dict, quick: bool) -> dict:
    tc = copy.deepcopy(tc)
    tc["optim"].update(steps=30, val_every=5, checkpoint_every=5, horizons=[[0, 2.0]], warmup=2)
    tc["scenarios"].update(batch=16, val=32, test=64)
    tc["eval"] = {"T": 5.0}
    tc["baseline"]["method"] = "none"
    tc["robust"] = {"alpha": 0.75, "every": 5, "pool": 16, "attack_steps": 2, "weight": 0.5}
    tc["robust"]["set"] = str(HERE / "robust_set.toml")
    if quick:
        tc["optim"].update(steps=2, val_every=1, checkpoint_every=1, horizons=[[0, 0.3]], warmup=1)
        tc["scenarios"].update(batch=4, val=4, test=4)
        tc["eval"] = {"T": 0.5}
        tc["cost"]["chatter_from"] = 0.05
        tc["robust"].update(pool=2, attack_steps=1)
    return tc


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="runs/robust")
    ap.add_argument("--modes", nargs="+", default=["none", "cvar", "minmax"])
    ap.add_argument("--starts", type=int, default=256, help="starts of the fresh attack")
    ap.add_argument("--iters", type=int, default=4, help="iterations of the fresh attack")
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)

    from _common import load, start_jax

    jax = start_jax()

    from jaxsmc.robust import attack as A
    from jaxsmc.robust import sets as Z
    from jaxsmc.tuner import reparam as R
    from jaxsmc.tuner.config import validate
    from jaxsmc.tuner.loop import train
    from jaxsmc.tuner.run import Run
    from jaxsmc.workflows.attack_job import nominal_scale

    out = Path(args.out)
    dset = Z.load_set(str(HERE / "robust_set.toml"))
    gains, runs = {}, {}
    for mode in args.modes:
        tc = small(load("default.toml"), args.quick)
        tc["robust"]["mode"] = mode
        tc = validate(tc)
        run = Run(tc, jax.devices(), log=lambda s: None)
        res = train(run, out / mode)
        gains["paper"] = run.u0
        gains[{"none": "nominal-tuned"}.get(mode, f"{mode}-tuned")] = res["u"]
        runs[mode] = run
        print(f"{mode}: best step {res['step']}, val {res['val']['total']:.3f}", flush=True)
    run = runs[args.modes[0]]
    tc = run.tc
    n_test, T = tc["scenarios"]["test"], tc["eval"]["T"]
    cfg_eval = run.cfg(T)
    starts = run.pad(args.starts)
    ctx = A.Context(cfg_eval, dset, "itae", nominal_scale(cfg_eval), run.devices, starts)
    rows = []
    for name, u in gains.items():
        test = run.cost_of(u, "test", n_test, T)
        ctx.cfg = R.apply(cfg_eval, run.params, u)
        worst, _ = A.gradient_attack(ctx, args.iters * starts, seed=12345, keep=1)
        rows.append(
            {
                "gains": name,
                "heldout_total": test["total"],
                "heldout_tracking": test["tracking"],
                "heldout_chatter": test["chatter"],
                "heldout_failures": test["failures"],
                "attack_worst_itae": float(worst.values[0]),
            }
        )
        print(rows[-1], flush=True)
    nom = next((r for r in rows if r["gains"] == "nominal-tuned"), None)
    lines = [
        f"Held-out: {n_test} `test` scenarios of '{tc['scenarios']['family']}', {T:g} s, exact controller "
        "(paper = 1). Fresh attack: projected gradient ascent on the ITAE in tuning/robust_set.toml, "
        f"{starts} starts x {args.iters} iterations, seed 12345.",
        "",
        "| gains | held-out cost | held-out tracking | held-out chattering | diverged "
        "| fresh-attack worst ITAE | worst / nominal-tuned | held-out tracking / nominal-tuned |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        rel = "" if nom is None else f"{r['attack_worst_itae'] / nom['attack_worst_itae']:.3f}"
        relm = "" if nom is None else f"{r['heldout_tracking'] / nom['heldout_tracking']:.3f}"
        lines.append(
            f"| {r['gains']} | {r['heldout_total']:.3f} | {r['heldout_tracking']:.3f} | "
            f"{r['heldout_chatter']:.3f} | {r['heldout_failures']} | "
            f"{r['attack_worst_itae']:.5g} | {rel} | {relm} |"
        )
    out.mkdir(parents=True, exist_ok=True)
    (out / "table.md").write_text("\n".join(lines) + "\n")
    (out / "results.json").write_text(json.dumps(rows, indent=1))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
