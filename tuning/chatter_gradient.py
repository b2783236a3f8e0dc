"""How much of the chattering its gradient can remove: at given gains, the gradient of the training
loss's chattering term (surrogate backward) against what a step along it does to the exact
chattering.

With the loss linear in the chattering weight, :math:`g_c = \\nabla L(w{=}1) - \\nabla L(w{=}0)` is
the chattering term's gradient in the tuned parameters ``u``. A step of length ``h`` along
:math:`-g_c/|g_c|` should lower the term by :math:`h|g_c|` to first order; the script prints that
prediction beside the measured change of the training chattering term (same minibatch, exact
forward) and of the validation chattering and tracking (exact controller, evaluation horizon).

    python tuning/chatter_gradient.py CHECKPOINT [--term adapt] [robust_compare options: --seed 1 ...]

``--term adapt``: the same along the gradient of the adaptive-gain term (:math:`\\zeta_1` at the
end of the rollout, ``cost.w_adapt``'s term) instead: the chattering of super-twisting scales with
:math:`\\zeta_1` and :math:`\\zeta_2 = 2\\tau\\zeta_1`.

``CHECKPOINT``: a tuning run's ``checkpoint.npz`` (its ``u.*`` entries); the set-up (scenarios,
horizon, cost) is robust_compare.py's for the same options.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE))
import robust_compare  # noqa: E402
from _common import load, start_jax  # noqa: E402

STEPS = (0.01, 0.03, 0.1, 0.3)
"""Step lengths in u along the normalised chattering gradient."""


def main(argv=None):
    ap = robust_compare.parser()
    ap.add_argument("checkpoint", type=Path, help="a tuning run's checkpoint.npz")
    ap.add_argument("--term", choices=("chatter", "adapt"), default="chatter", help="term to step against")
    args = ap.parse_args(argv)
    ck = args.checkpoint
    jax = start_jax()
    import jax.numpy as jnp

    from jaxsmc.tuner.config import updated, validate
    from jaxsmc.tuner.run import Run

    tc = validate(robust_compare.small(load("default.toml"), args))
    run = Run(tc, jax.devices(), log=lambda s: None)
    z = np.load(ck)
    missing = [k for k in run.u0 if f"u.{k}" not in z.files]
    if missing:
        sys.exit(f"{ck}: no u.{missing[0]} (the tuned parameters here: {', '.join(run.u0)})")
    u = {k: jnp.asarray(z[f"u.{k}"], run.u0[k].dtype) for k in run.u0}
    step = tc.optim.steps - 1  # the last horizon of the schedule, one fixed minibatch
    _, t1, g1 = run.value_and_grad(u, step, 1.0)
    if args.term == "chatter":  # the loss is linear in the traced chattering weight
        _, _, g0 = run.value_and_grad(u, step, 0.0)
    else:  # w_adapt is not traced: the same loss with the term's weight one higher
        tc2 = updated(tc, cost={"w_adapt": tc.cost.w_adapt + 1.0})
        g0, g1 = g1, Run(tc2, jax.devices(), log=lambda s: None).value_and_grad(u, step, 1.0)[2]
    gc = {k: g1[k] - g0[k] for k in u}
    norm = float(jnp.sqrt(sum(jnp.sum(v * v) for v in gc.values())))
    if norm == 0.0:  # e.g. the adapt term while every zeta1 is below its floor (it grows at eta)
        print(f"{ck}: the {args.term} term's gradient is zero at these gains: no direction to step along")
        return
    n_val, T = tc.scenarios.val, tc.eval.T
    v0 = run.cost_of(u, "val", n_val, T)
    print(f"{ck}: training chattering term {float(t1['chatter']):.4f}, |{args.term} gradient| {norm:.4f}")
    print(
        f"| h | predicted change of the {args.term} term | training chattering | validation chattering "
        "| validation tracking |"
    )
    print("|---|---|---|---|---|")
    for h in STEPS:
        un = {k: u[k] - h * gc[k] / norm for k in u}
        _, tn, _ = run.value_and_grad(un, step, 1.0)
        vn = run.cost_of(un, "val", n_val, T)
        print(
            f"| {h:g} | {-h * norm:+.4f} | {float(tn['chatter']) - float(t1['chatter']):+.4f} | "
            f"{vn['chatter'] - v0['chatter']:+.4f} | {vn['tracking'] - v0['tracking']:+.4f} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
