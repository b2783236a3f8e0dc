"""Nominal against robust tuning: the default tuning shrunk, run with ``robust.mode`` none, cvar
and minmax (pool attacked in ``robust_set.toml``), the min-max also searched by CMA-ES
(``cmaes``: ``robust.method = "cmaes"``, :mod:`jaxsmc.tuner.robust_es`); each result (and the
paper gains) evaluated on held-out ``test`` scenarios (mean tracking, chattering, total cost;
paper = 1) and by fresh gradient attacks in the same set (worst ITAE over ``--seeds``, other
seeds than the min-max pool's and the validation attack's). Every run has the same tuning cost
(``--w-chatter``, ``--chatter-cap``, ``--dual-rate``); only the loss differs. Writes ``table.md``
and ``results.json`` into ``--out``, and each run's best gains as ``--out/<run>/gains.toml``
(``jaxsmc attack --gains`` takes them).

    python tuning/robust_compare.py --out runs/robust [--modes none cvar minmax cmaes] [--x0 rest]
        [--cold] [--quick]

By default the robust runs are robust fine-tuning: they start from the nominal run's best gains
(``--robust-steps`` more steps at ``--robust-lr``) and keep the checkpoint of the lowest worst
case of a validation attack (``robust.select = "attack"``) among those whose validation
chattering is at most ``--select-cap`` (paper = 1; 0.95 leaves a margin for the held-out
scenarios) and whose validation cost is at most ``--slack`` times the nominal gains'; the
nominal gains continued the same steps with the nominal selection (``nominal-continued``) show
what the extra steps alone give. ``--cold``: every run from the paper gains with ``--steps``
steps, the checkpoint chosen on the validation cost.

``--x0 rest`` (default) starts every rollout (training, validation, held-out, pool and fresh
attack) at rest on the reference, the helix's start, so that every cost measures the response to
the disturbance and the mismatch; ``--x0 paper`` keeps the paper's initial state (1 m / 1 rad off
the reference), whose ITAE is mostly the initial transient.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE))
from _common import compare_size, load, start_jax  # noqa: E402

X0 = {"rest": "[1,0,0,1,0,0.5,0,0,0,0,0,0]", "paper": None}
"""The initial states of ``--x0``: at rest on the helix's start (x, dx, y, dy, z, dz, ...), or the
preset's own."""


def small(tc: dict, args, steps: int | None = None) -> dict:
    tc = compare_size(tc, steps or args.steps, args.batch, args.quick, args.horizon)
    tc["cost"].update(w_chatter=args.w_chatter, chatter_cap=args.chatter_cap, dual_rate=args.dual_rate)
    tc["baseline"]["method"] = "none"
    tc["scenarios"]["seed"] = args.seed
    tc["robust"] = {
        "alpha": args.alpha,
        "every": args.every,
        "pool": 2 if args.quick else args.pool,
        "attack_steps": 1 if args.quick else args.attack_steps,
        "weight": args.weight,
        "attack_cost": args.attack_cost,
        "set": str(HERE / "robust_set.toml"),
    }
    if X0[args.x0] is not None:
        tc["base"]["set"] = [*tc["base"]["set"], f"sim.x0={X0[args.x0]}"]
    return tc


def parser() -> argparse.ArgumentParser:
    """The options of this script (also read by tuning/chatter_gradient.py, for the same set-up)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="runs/robust")
    ap.add_argument(
        "--modes",
        nargs="+",
        choices=["none", "cvar", "minmax", "cmaes"],
        default=["none", "cvar", "minmax", "cmaes"],
        help="cmaes: the min-max searched by CMA-ES (robust.method = 'cmaes'), fine-tuning only",
    )
    ap.add_argument("--starts", type=int, default=256, help="starts of the fresh attack")
    ap.add_argument("--iters", type=int, default=4, help="iterations of the fresh attack")
    ap.add_argument("--x0", choices=list(X0), default="rest", help="initial state of every rollout")
    ap.add_argument("--steps", type=int, default=30, help="tuning steps of every run")
    ap.add_argument("--horizon", type=float, default=2.0, help="seconds of every training rollout")
    ap.add_argument("--batch", type=int, default=16, help="training scenarios per step")
    ap.add_argument("--w-chatter", type=float, default=0.5, help="cost.w_chatter of every run")
    ap.add_argument(
        "--chatter-cap",
        type=float,
        default=0.0,
        help="cost.chatter_cap of every run (0: off; 1: the paper's)",
    )
    ap.add_argument(
        "--dual-rate", type=float, default=0.0, help="cost.dual_rate of every run (needs --chatter-cap)"
    )
    ap.add_argument("--alpha", type=float, default=0.75, help="robust.alpha (cvar)")
    ap.add_argument("--pool", type=int, default=16, help="robust.pool (minmax)")
    ap.add_argument("--every", type=int, default=5, help="robust.every (minmax)")
    ap.add_argument("--weight", type=float, default=0.5, help="robust.weight (minmax)")
    ap.add_argument(
        "--attack-steps", type=int, default=2, help="robust.attack_steps (minmax): iterations per refresh"
    )
    ap.add_argument(
        "--attack-cost", default="itae", help="robust.attack_cost (minmax): 'tuning' or a cost name"
    )
    ap.add_argument("--cold", action="store_true", help="robust runs from the paper gains, nominal selection")
    ap.add_argument("--robust-steps", type=int, default=30, help="steps of the robust fine-tuning")
    ap.add_argument("--robust-lr", type=float, default=0.015, help="optim.lr of the robust fine-tuning")
    ap.add_argument(
        "--robust-w-chatter",
        type=float,
        default=0.0,
        help="cost.w_chatter of the robust fine-tuning (0: --w-chatter)",
    )
    ap.add_argument(
        "--robust-params",
        nargs="+",
        default=[],
        help="gains tuned in the fine-tuning (and nominal-continued) beside tune.params, e.g. mu",
    )
    ap.add_argument(
        "--robust-dual-rate",
        type=float,
        default=0.0,
        help="cost.dual_rate of the robust fine-tuning against --select-cap (0: a fixed weight)",
    )
    ap.add_argument(
        "--robust-val-every", type=int, default=2, help="optim.val_every of the robust fine-tuning"
    )
    ap.add_argument(
        "--select-cap", type=float, default=0.95, help="validation chattering cap of the selection"
    )
    ap.add_argument("--slack", type=float, default=1.1, help="robust.slack of the selection")
    ap.add_argument("--val-starts", type=int, default=64, help="robust.val_starts")
    ap.add_argument("--val-iters", type=int, default=4, help="robust.val_iters")
    ap.add_argument("--es-pool", type=int, default=64, help="robust.pool of the cmaes mode")
    ap.add_argument("--es-every", type=int, default=3, help="robust.every of the cmaes mode (generations)")
    ap.add_argument(
        "--es-attack-steps", type=int, default=4, help="robust.attack_steps of the cmaes mode's pool attack"
    )
    ap.add_argument("--es-starts", type=int, default=128, help="robust.attack_starts of the cmaes mode")
    ap.add_argument(
        "--es-batch", type=int, default=64, help="training scenarios of the cmaes mode's constraints"
    )
    ap.add_argument("--sigma0", type=float, default=0.2, help="robust.sigma0 of the cmaes mode")
    ap.add_argument(
        "--es-weight",
        type=float,
        default=1.0,
        help="robust.weight of the cmaes mode (1: the pool's worst case alone; 0: the nominal cost alone)",
    )
    ap.add_argument("--penalty", type=float, default=20.0, help="robust.penalty of the cmaes mode")
    ap.add_argument("--seeds", type=int, nargs="+", default=[12345, 23456], help="fresh attacks' seeds")
    ap.add_argument("--seed", type=int, default=0, help="scenarios.seed of every run")
    ap.add_argument("--quick", action="store_true")
    return ap


def main(argv=None):
    ap = parser()
    args = ap.parse_args(argv)
    if args.quick:  # a smoke size: tiny attacks
        args.starts, args.iters, args.val_starts, args.val_iters, args.seeds = 4, 1, 2, 1, args.seeds[:1]
        args.es_pool, args.es_starts, args.es_attack_steps, args.es_batch = 2, 2, 1, 4
    if not args.cold and args.modes[0] != "none":
        ap.error("robust fine-tuning starts from the nominal run: --modes must begin with none (or --cold)")
    if args.cold and "cmaes" in args.modes:
        ap.error("--modes cmaes is a fine-tuning from the nominal run: drop --cold")

    jax = start_jax()

    from jaxsmc.io import atomic_write
    from jaxsmc.robust import attack as A
    from jaxsmc.robust import set_toml
    from jaxsmc.tuner import reparam as R
    from jaxsmc.tuner.config import validate
    from jaxsmc.tuner.loop import train
    from jaxsmc.tuner.report import gains_toml
    from jaxsmc.tuner.robust_es import cmaes_minmax
    from jaxsmc.tuner.run import Run
    from jaxsmc.workflows.attack_job import nominal_scale

    out = Path(args.out)
    dset = set_toml.load_set(str(HERE / "robust_set.toml"))
    tuned, runs, wall = {}, {}, {}  # tuned: name -> (the run, its gains u: run.params say which)
    plan = [(m, m) for m in args.modes]
    if not args.cold:
        plan = [("none", "none")] + [
            (m, "minmax-cmaes" if m == "cmaes" else f"{m}-fine") for m in args.modes if m != "none"
        ]
        plan.append(("none", "continued"))
    start = None
    for mode, label in plan:
        fine = not args.cold and label != "none"
        tc = small(load("default.toml"), args, args.robust_steps if fine else None)
        tc["robust"]["mode"] = mode
        if fine:
            tc["optim"].update(lr=args.robust_lr, val_every=args.robust_val_every)
            tc["tune"]["params"] = [*tc["tune"]["params"], *args.robust_params]
            if args.robust_w_chatter:
                tc["cost"]["w_chatter"] = args.robust_w_chatter
            if label != "continued":
                tc["cost"]["chatter_cap"] = max(tc["cost"]["chatter_cap"], args.select_cap)
                if args.robust_dual_rate:  # the chattering weight as the cap's multiplier
                    tc["cost"]["dual_rate"] = args.robust_dual_rate
                tc["robust"].update(
                    select="attack", slack=args.slack, val_starts=args.val_starts, val_iters=args.val_iters
                )
        if mode == "cmaes":
            tc["robust"].update(
                mode="minmax",
                method="cmaes",
                pool=args.es_pool,
                every=args.es_every,
                attack_steps=args.es_attack_steps,
                attack_starts=args.es_starts,
                sigma0=args.sigma0,
                penalty=args.penalty,
                weight=args.es_weight,
            )
            tc["scenarios"]["batch"] = args.es_batch
        tc = validate(tc)
        run = Run(tc, jax.devices(), log=lambda s: None)
        res = (cmaes_minmax if mode == "cmaes" else train)(run, out / label, u_start=start if fine else None)
        atomic_write(
            out / label / "gains.toml", gains_toml(run, res["u"], f"robust_compare {label}, seed {args.seed}")
        )
        if label == "none":
            start = res["u"]
        tuned.setdefault("paper", (run, run.u0))
        name = {"none": "nominal-tuned", "continued": "nominal-continued"}.get(label, f"{label}-tuned")
        tuned[name] = (run, res["u"])
        runs[label] = run
        wall[label] = res["history"][-1]["wall_s"]
        best = f"best step {res['step']}, val {res['val']['total']:.3f}"
        print(f"{label}: {best}, {wall[label]:.0f} s", flush=True)
    run = runs[plan[0][1]]
    tc = run.tc
    n_test, T = tc.scenarios.test, tc.eval.T
    cfg_eval = run.cfg(T)
    starts = run.pad(args.starts)
    ctx = A.Context(cfg_eval, dset, "itae", nominal_scale(cfg_eval), run.devices, starts)
    rows = []
    for name, (own, u) in tuned.items():
        test = own.cost_of(u, "test", n_test, T)
        ctx.cfg = R.apply(cfg_eval, own.params, u)
        worst = max(
            float(A.gradient_attack(ctx, args.iters * starts, seed=seed, keep=1)[0].values[0])
            for seed in args.seeds
        )
        rows.append(
            {
                "gains": name,
                "heldout_total": test["total"],
                "heldout_tracking": test["tracking"],
                "heldout_chatter": test["chatter"],
                "heldout_failures": test["failures"],
                "attack_worst_itae": worst,
            }
        )
        print(rows[-1], flush=True)
    nom = next((r for r in rows if r["gains"] == "nominal-tuned"), None)
    r = tc.robust
    lines = [
        f"Setting: --x0 {args.x0}, seed {args.seed}, {tc.optim.steps} steps of "
        f"{tc.scenarios.batch} scenarios at "
        f"{tc.optim.horizons[0][1]:g} s, cost.w_chatter {tc.cost.w_chatter:g}, "
        f"chatter_cap {tc.cost.chatter_cap:g}, dual_rate {tc.cost.dual_rate:g}; cvar alpha "
        f"{r.alpha:g}; minmax pool {r.pool} refreshed every {r.every} steps by "
        f"{r.attack_steps} iterations on '{r.attack_cost}', weight {r.weight:g}. Tuning seconds: "
        + ", ".join(f"{m} {w:.0f}" for m, w in wall.items())
        + "."
        + (
            ""
            if args.cold
            else f" Robust fine-tuning: {args.robust_steps} steps at lr {args.robust_lr:g} from the "
            f"nominal run's best gains, validated every {args.robust_val_every} steps"
            + (f", cost.w_chatter {args.robust_w_chatter:g}" if args.robust_w_chatter else "")
            + (f", cost.dual_rate {args.robust_dual_rate:g}" if args.robust_dual_rate else "")
            + (f", also tuning {', '.join(args.robust_params)}" if args.robust_params else "")
            + "; checkpoint "
            "of the lowest worst case of a validation attack "
            f"({args.val_starts} starts x {args.val_iters} iterations) with validation chattering <= "
            f"{args.select_cap:g} and validation cost <= {args.slack:g} x the nominal gains'; "
            "nominal-continued: the nominal gains continued as long, nominal selection."
        )
        + (
            f" minmax-cmaes: CMA-ES min-max (robust.method = 'cmaes') from the nominal run's best gains, "
            f"{args.robust_steps} generations from sigma0 {args.sigma0:g}, the worst ITAE of a pool of "
            f"{args.es_pool} attacked points (weight {args.es_weight:g}; refreshed every "
            f"{args.es_every} generations by "
            f"{args.es_starts} starts x {args.es_attack_steps} iterations), chattering <= "
            f"{args.select_cap:g} and cost <= "
            f"{args.slack:g} x the start's on {args.es_batch} training scenarios (penalty {args.penalty:g}), "
            "the same selection."
            if "cmaes" in args.modes
            else ""
        ),
        "",
        f"Held-out: {n_test} `test` scenarios of '{tc.scenarios.family}', {T:g} s, exact controller "
        "(paper = 1). Fresh attack: projected gradient ascent on the ITAE in tuning/robust_set.toml, "
        f"{starts} starts x {args.iters} iterations, the worst over seeds {', '.join(map(str, args.seeds))}.",
        "",
        "| gains | held-out cost | held-out tracking | held-out chattering | diverged "
        "| fresh-attack worst ITAE | worst / nominal-tuned | held-out cost / nominal-tuned "
        "| held-out tracking / nominal-tuned |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    rel = lambda row, k: "" if nom is None else f"{row[k] / nom[k]:.3f}"  # noqa: E731
    for row in rows:
        lines.append(
            f"| {row['gains']} | {row['heldout_total']:.3f} | {row['heldout_tracking']:.3f} | "
            f"{row['heldout_chatter']:.3f} | {row['heldout_failures']} | {row['attack_worst_itae']:.5g} | "
            + " | ".join(rel(row, k) for k in ("attack_worst_itae", "heldout_total", "heldout_tracking"))
            + " |"
        )
    out.mkdir(parents=True, exist_ok=True)
    (out / "table.md").write_text("\n".join(lines) + "\n")
    (out / "results.json").write_text(json.dumps(rows, indent=1))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
