"""Times of one tuning gradient: reverse mode (segment checkpointing) against forward mode (jvp
sensitivities), and one optimiser step over 256 scenarios x 20 s against a forward evaluation of
the same batch, and the gradient's peak memory at several horizons. Prints a table; run on an idle
machine:  python benchmarks/tuning_step.py"""

import argparse
import dataclasses
import time

import jax
import jax.numpy as jnp

from jaxsmc.batch.bench import _peak_bytes
from jaxsmc.batch.evaluate import configure_cpu_devices

configure_cpu_devices()

import optax  # noqa: E402

from jaxsmc.batch import evaluate as E  # noqa: E402
from jaxsmc.tuner import reparam as R  # noqa: E402
from jaxsmc.tuner import tuning as TU  # noqa: E402


def best(fn, *a, repeats=2):
    jax.block_until_ready(fn(*a))
    t = float("inf")
    for _ in range(repeats):
        s = time.perf_counter()
        jax.block_until_ready(fn(*a))
        t = min(t, time.perf_counter() - s)
    return t


def tuning_config(horizon, batch, **optim):
    """The default tuning config at one training horizon and batch size; the chattering
    estimate's start is capped at half the horizon, so that short horizons stay valid."""
    tc = TU.default_config()
    return TU.updated(
        tc,
        optim={"horizons": [[0, horizon]], **optim},
        scenarios={"batch": batch},
        cost={"chatter_from": min(tc.cost.chatter_from, horizon / 2)},
    )


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--batch", type=int, default=256)
    ap.add_argument("--horizon", type=float, default=20.0)
    ap.add_argument("--modes-batch", type=int, default=32)
    ap.add_argument("--modes-horizon", type=float, default=2.0)
    a = ap.parse_args()
    devs = jax.devices()
    rows = []
    for mode in ("reverse", "forward"):
        run = TU.Run(tuning_config(a.modes_horizon, a.modes_batch, gradient=mode), devs)
        t = best(lambda u, run=run: run.value_and_grad(u, 0)[2], run.u0)
        rows.append(
            (
                f"gradient, {mode} mode, {a.modes_batch} x {a.modes_horizon:g} s, "
                f"{sum(v.size for v in run.u0.values())} parameters",
                t,
            )
        )
    tc = tuning_config(a.horizon, a.batch)
    run = TU.Run(tc, devs)
    sc = run.train_batch(0)
    fwd = E.make_evaluator(run.cfg(a.horizon), sc, devs)
    t_fwd = best(fwd, R.apply(run.cfg(a.horizon), run.params, run.u0), sc)
    opt = TU.make_optimizer(tc)
    state = opt.init(run.u0)

    def step(u):
        _, _, g = run.value_and_grad(u, 0)
        upd, _ = opt.update(g, state, u)
        return optax.apply_updates(u, upd)

    t_step = best(step, run.u0)
    rows.append((f"forward evaluation, {a.batch} x {a.horizon:g} s", t_fwd))
    rows.append((f"optimiser step, {a.batch} x {a.horizon:g} s (x forward: {t_step / t_fwd:.2f})", t_step))
    print(f"| case ({devs[0].platform} x{len(devs)}) | seconds |\n|---|---|")
    for name, t in rows:
        print(f"| {name} | {t:.3f} |")
    print(f"\n| gradient, {a.batch} scenarios, horizon (s) | peak memory (MiB) |\n|---|---|")
    for T in (a.horizon / 4, a.horizon / 2, a.horizon):
        print(f"| {T:g} | {gradient_peak_bytes(tuning_config(T, a.batch), devs, T) / 2**20:.1f} |")


def gradient_peak_bytes(tc, devs, T):
    """XLA's peak memory (arguments, outputs, temporaries) of the compiled training gradient of
    ``tc`` (training horizon ``T``)."""
    run = TU.Run(tc, devs)
    norm = run.norm("train", run.pad(tc.scenarios.batch), T, train=True)
    base = dataclasses.replace(run.cfg(T, train=True), ops=run.ops)
    sc = run.train_batch(0)
    fn = E.make_value_and_grad(
        base, sc, devs, TU.make_cost(tc, norm, train=True), has_aux=True, n_args=1, wrt=R.FIELDS
    )
    w = jnp.asarray(tc.cost.w_chatter, jnp.float32)
    return _peak_bytes(fn.lower(R.apply(base, run.params, run.u0), sc, w).compile())


if __name__ == "__main__":
    main()
