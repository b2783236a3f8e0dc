"""Gradient tuning against the gradient-free baselines (CMA-ES with a sweep of sigma0, optuna's
TPE) at equal rollouts and at equal wall-clock, over several seeds; writes ``table.md``,
``results.json`` and ``fig_baselines.png`` (the best validation cost so far, exact controller,
against rollouts and against seconds) into ``--out``.

    python tuning/baselines_compare.py --out runs/baselines [--seeds 0 1] [--sigmas 0.2 0.5 1.0] [--quick]

Every method tunes the same parameters on the same reparameterisation and cost, from the paper
gains, on training scenarios of the seed's splits; the held-out numbers are the ``test`` split's.
Compilation is warmed up before any clock starts.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE))
from _common import compare_size, load, start_jax  # noqa: E402


def small(tc: dict, quick: bool) -> dict:
    tc = compare_size(tc, 20, quick=quick)
    tc["baseline"].update({"batch": 2, "popsize": 4} if quick else {"batch": 4})
    return tc


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="runs/baselines")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--sigmas", type=float, nargs="+", default=[0.2, 0.5, 1.0], help="CMA-ES sigma0 sweep")
    ap.add_argument("--sigma-time", type=float, default=0.5, help="the sigma0 also run at equal wall-clock")
    ap.add_argument("--quick", action="store_true", help="a toy size, for CI")
    args = ap.parse_args(argv)

    jax = start_jax()

    from jaxsmc.tuner import baselines as B
    from jaxsmc.tuner.config import validate
    from jaxsmc.tuner.loop import train
    from jaxsmc.tuner.run import Run

    out = Path(args.out)
    rows, curves = [], {}
    for seed in args.seeds:
        tc = small(load("default.toml"), args.quick)
        tc["scenarios"]["seed"] = seed
        tc = validate(tc)
        run = Run(tc, jax.devices(), log=lambda s: None)
        n_test, T = tc.scenarios.test, tc.eval.T
        # warm up every compiled piece before a clock starts
        run.value_and_grad(run.u0, 0)
        B._train_cost(run, run.u0, run.horizon(tc.optim.steps - 1), 0, run.pad(tc.baseline.batch))
        run.cost_of(run.u0, "val", tc.scenarios.val, T)
        test0 = run.cost_of(run.u0, "test", n_test, T)
        res = train(run, out / f"seed{seed}" / "gradient")
        wall = res["history"][-1]["wall_s"]
        budget = tc.optim.steps * run.pad(tc.scenarios.batch)
        hist = [
            {
                "rollouts": (r["step"]) * run.pad(tc.scenarios.batch),
                "seconds": r["wall_s"],
                "val_total": r["val_total"],
            }
            for r in res["history"]
            if r["val_total"] is not None
        ]
        curves[f"gradient s{seed}"] = hist
        rows.append(
            _row(
                "gradient",
                seed,
                "",
                budget,
                wall,
                res["val"],
                run.cost_of(res["u"], "test", n_test, T),
                test0,
            )
        )
        variants = [("cmaes", s) for s in args.sigmas] + [("tpe", None)]
        for method, sigma in variants:
            settings = dataclasses.replace(tc.baseline, method=method, sigma0=sigma or tc.baseline.sigma0)
            for mode, kw in (
                ("rollouts", {"budget": budget}),
                ("seconds", {"budget": 10**9, "seconds": wall}),
            ):
                b = B.run_baseline(run, **kw, settings=settings)
                tag = f"{method}{'' if sigma is None else f' σ0={sigma:g}'} ({mode}) s{seed}"
                curves[tag] = b["history"]
                rows.append(
                    _row(
                        f"{method} (equal {mode})",
                        seed,
                        "" if sigma is None else f"σ0={sigma:g}, λ={b['setup'].get('popsize', '')}",
                        b["rollouts"],
                        b["seconds"],
                        b["val"],
                        run.cost_of(b["u"], "test", n_test, T),
                        test0,
                    )
                )
                print(rows[-1], flush=True)
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps({"rows": rows, "curves": curves}, indent=1))
    (out / "table.md").write_text(_table(rows))
    _figure(curves, out / "fig_baselines.png")
    print(_table(rows))


def _row(method, seed, setup, rollouts, seconds, val, test, test0):
    return {
        "method": method,
        "seed": seed,
        "setup": setup,
        "rollouts": int(rollouts),
        "seconds": float(seconds),
        "val_total": val["total"],
        "test_total": test["total"],
        "test_tracking": test["tracking"],
        "test_chatter": test["chatter"],
        "test_failures": test["failures"],
        "paper_test_total": test0["total"],
    }


def _table(rows):
    lines = [
        "| method | seed | set-up | rollouts | seconds | val cost | held-out cost | held-out tracking "
        "| held-out chattering | diverged |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['method']} | {r['seed']} | {r['setup']} | {r['rollouts']} | {r['seconds']:.0f} | "
            f"{r['val_total']:.3f} | {r['test_total']:.3f} | {r['test_tracking']:.3f} | "
            f"{r['test_chatter']:.3f} | {r['test_failures']} |"
        )
    return "\n".join(lines) + "\n"


def _figure(curves, path):
    from jaxsmc import plots

    plt = plots.plt
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for name, h in curves.items():
        if not h:
            continue
        best = [min(r["val_total"] for r in h[: i + 1]) for i in range(len(h))]  # what it returns
        for ax, key in zip(axes, ("rollouts", "seconds")):
            ax.plot([r[key] for r in h], best, marker=".", lw=0.9, label=name)
    for ax, lab in zip(axes, ("scenario-rollouts", "seconds (shared 2-core host)")):
        ax.set_xlabel(lab)
        ax.set_ylabel("best validation cost so far (paper = 1.786)")
        ax.set_xscale("log")
        ax.grid(alpha=0.3)
    axes[1].legend(fontsize=6)
    plots._save(fig, path)


if __name__ == "__main__":
    main()
