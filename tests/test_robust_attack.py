"""The attack: per-scenario gradients equal finite differences (smooth surrogate, float64), the
worst-kept bookkeeping, the three methods on a tiny problem, budgets, costs."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxsmc
from jaxsmc.control import surrogates
from jaxsmc.robust import attack as A
from jaxsmc.robust import costs as C
from jaxsmc.robust import sets as Z
from jaxsmc.sim.config import ConfigError
from jaxsmc.sim.rollout import rollout

SET = Z.DisturbanceSet(K=2, J=1, D=(1.0,) * 6, D_rate=(3.0,) * 6, step_time=(0.05, 0.25))


def _cfg(T=0.3):
    return jaxsmc.build(jaxsmc.load("paper", overrides=[f"sim.T={T}"]), np.float64)


def test_gradient_of_each_scenario_equals_finite_differences():
    cfg = dataclasses.replace(_cfg(), ops=surrogates.make("smooth"))
    p = Z.sample(SET, jax.random.key(0), 4, jnp.float64)
    scale = {"tv0": jnp.ones(4), "T": jnp.asarray(0.3)}
    devs = jax.devices()[:2]
    f = A.make_cost_fn(cfg, SET, C.itae, p, devs)
    vg = A.make_cost_and_grad(cfg, SET, C.itae, p, devs)
    v, g = vg(cfg, jax.tree.map(np.asarray, p), scale)
    np.testing.assert_allclose(
        np.asarray(v), np.asarray(f(cfg, jax.tree.map(np.asarray, p), scale)), rtol=1e-12
    )
    # a random direction in every coordinate at once, per scenario
    dirs = {
        k: jax.random.normal(jax.random.fold_in(jax.random.key(1), i), getattr(p, k).shape, jnp.float64)
        for i, k in enumerate(Z.FLOATS)
    }
    h = 1e-6
    shift = lambda s: p.with_floats({k: getattr(p, k) + s * dirs[k] for k in Z.FLOATS})  # noqa: E731
    fd = (np.asarray(f(cfg, shift(h), scale)) - np.asarray(f(cfg, shift(-h), scale))) / (2 * h)
    ad = sum(np.sum(np.asarray(g[k] * dirs[k]).reshape(-1, 4), axis=0) for k in Z.FLOATS)
    np.testing.assert_allclose(ad, fd, rtol=1e-4)


def test_worst_keeps_the_highest_in_order():
    p = Z.sample(SET, jax.random.key(0), 6)
    w = A.Worst(3).update([1.0, 5.0, np.nan, 2.0], Z.take(p, slice(0, 4)))
    w2 = w.update([4.0, 0.5], Z.take(p, slice(4, 6)))
    np.testing.assert_array_equal(w2.values, [5.0, 4.0, 2.0])
    np.testing.assert_array_equal(w2.points.seed, np.asarray(p.seed)[[1, 4, 3]])
    assert w.values.tolist() == [5.0, 2.0, 1.0]  # update is pure


def test_costs_known_answers():
    m = rollout(_cfg(0.2), store=False).metrics
    scale = {"tv0": np.asarray(m.tv_rate), "T": 0.2}
    assert float(C.itae(m, scale)) == pytest.approx(float(np.sum(m.itae[:3])))
    assert float(C.chatter(m, scale)) == pytest.approx(1.0)
    div = m._replace(diverged=jnp.asarray(True), t_div=jnp.asarray(0.05))
    assert float(C.divergence(div, scale)) == pytest.approx(2.0 - 0.05 / 0.2)
    assert 0.0 <= float(C.divergence(m, scale)) < 1.0
    with pytest.raises(ConfigError, match="unknown cost 'itea'"):
        C.get("itea")


@pytest.fixture(scope="module")
def ctx():
    cfg = _cfg(0.25)
    scale = {"tv0": [1.0] * 4, "T": 0.25}
    return A.Context(cfg, SET, "itae", scale, jax.devices()[:2], 8)


@pytest.mark.slow
def test_methods_spend_their_budget_and_keep_the_worst(ctx):
    for method in A.METHODS:
        worst, hist = A.run_method(ctx, method, 24, popsize=4, keep=3)
        assert hist[-1]["rollouts"] <= 24 and len(worst.values) == 3
        assert np.all(np.diff(worst.values) <= 0)
        assert [r["worst"] for r in hist] == sorted(r["worst"] for r in hist)
        # the kept values are the exact costs of the kept points
        idx = np.arange(8) % 3
        again = ctx.forward(Z.take(worst.points, idx))[:3]
        np.testing.assert_allclose(again, worst.values, rtol=1e-9)


def test_gradient_ascent_raises_the_cost_of_its_starts(ctx):
    worst, hist = A.gradient_attack(ctx, 8 * 4, lr=0.05, keep=8)
    first = A.gradient_attack(ctx, 8, lr=0.05, keep=8)[0]
    assert worst.values.mean() > first.values.mean()


def test_budget_smaller_than_a_population_is_an_error(ctx):
    with pytest.raises(ConfigError, match="smaller than one population"):
        A.gradient_attack(ctx, 4)
    with pytest.raises(ConfigError, match="unknown method 'bayes'"):
        A.run_method(ctx, "bayes", 8)


def test_interrupted_gradient_attack_resumes_to_the_same_result(ctx):
    calls = []

    def stop_at_2(row, total):
        calls.append(row)
        if len(calls) == 2:
            raise KeyboardInterrupt

    full = A.gradient_attack(ctx, 32, keep=3)[0]
    with pytest.raises(A.AttackInterrupted) as stop:
        A.gradient_attack(ctx, 32, keep=3, progress=stop_at_2)
    assert stop.value.state["iter"] == 2 and stop.value.worst.values is not None
    resumed = A.gradient_attack(ctx, 32, keep=3, resume=stop.value.state)[0]
    np.testing.assert_allclose(resumed.values, full.values, rtol=1e-12)
