"""Robust tuning: the CVaR loss's known answer and gradient weights, the config's [robust]
section, one step of each robust mode on a tiny config, and the CMA-ES min-max search (its
penalised objective's known answers, the pool's refresh, a resumed search equal to an
uninterrupted one)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from tiny_tuning import ES_MINMAX, tiny

from jaxsmc.robust import costs as C
from jaxsmc.robust import sets as Z
from jaxsmc.sim.config import ConfigError
from jaxsmc.tuner import robust as RB
from jaxsmc.tuner import robust_es as ES
from jaxsmc.tuner.run import Run


def test_cvar_at_the_quantile_is_the_mean_of_the_tail_and_weights_only_the_tail():
    c = jnp.asarray([1.0, 5.0, 2.0, 9.0, 3.0, 7.0, 4.0, 8.0])
    alpha = 0.75  # the worst two of eight
    eta = float(np.quantile(np.asarray(c), alpha))
    f = RB.cvar_cost(lambda m, w: (m, {}), alpha)
    val = jnp.mean(f(c, None, eta)[0])
    # between the 6th and 7th order statistics the objective is flat in eta: its value is the tail mean
    assert float(val) == pytest.approx(np.mean([9.0, 8.0]), rel=1e-12)
    g = jax.grad(lambda x: jnp.mean(f(x, None, eta)[0]))(c)
    w = np.asarray(g)
    assert np.all(w[np.asarray(c) > eta] == pytest.approx(1 / (len(c) * (1 - alpha))))
    assert np.all(w[np.asarray(c) < eta] == 0.0)


@pytest.mark.parametrize(
    "over, needle",
    [
        ({"mode": "worst"}, "robust.mode"),
        ({"alpha": 1.0}, "robust.alpha: must be below 1"),
        ({"every": 0}, "robust.every"),
        ({"weight": 1.5}, "robust.weight"),
        ({"mode": "minmax", "set": "no_such_set.toml"}, "does not exist"),
        ({"attack_cost": "worst"}, "robust.attack_cost: expected 'tuning' or one of itae, ise, peak"),
        ({"select": "worst"}, "robust.select: expected one of val, attack, got 'worst'"),
        ({"slack": 0.5}, "robust.slack: 0 (off) or a factor of at least 1"),
        ({"val_starts": 0}, "robust.val_starts"),
        ({"val_iters": 1.5}, "robust.val_iters: expected a whole number in [1, inf), got 1.5"),
        ({"select": "attack", "set": "no_such_set.toml"}, "does not exist"),
        ({"method": "es"}, "robust.method: expected one of gradient, cmaes, got 'es'"),
        ({"method": "cmaes"}, "robust.mode must be 'minmax', got 'none'"),
        (
            {"mode": "minmax", "method": "cmaes", "sigma0": 0.0},
            "robust.sigma0: 0 is out of range; expected a number in (0, inf)",
        ),
        ({"popsize": 1}, "robust.popsize: 0 (CMA's default) or at least 2"),
        ({"attack_starts": 0}, "robust.attack_starts"),
        ({"penalty": -1.0}, "robust.penalty: -1 is out of range; expected a number in [0, inf)"),
        (
            {"mode": "minmax", "method": "cmaes", "pool": 64, "attack_starts": 16, "attack_steps": 2},
            "robust.pool: the CMA-ES search fills its pool from one attack of",
        ),
    ],
)
def test_bad_robust_section_names_the_field(over, needle):
    with pytest.raises(ConfigError) as err:
        tiny(robust=over)
    assert needle in str(err.value)


@pytest.mark.slow
@pytest.mark.parametrize("mode, weight", [("cvar", 0.5), ("minmax", 0.5), ("minmax", 1.0)])
def test_a_robust_step_gives_a_finite_loss_at_least_the_mean(mode, weight):
    tc = tiny(
        robust={"mode": mode, "pool": 2, "every": 2, "attack_steps": 1, "weight": weight},
        optim={"horizons": [[0, 0.1]]},
    )
    run = Run(tc, jax.devices()[:2])
    plain, _, _ = run.value_and_grad(run.u0, 0, plain=True)
    loss, terms, g = run.value_and_grad(run.u0, 0)
    assert np.isfinite(float(loss)) and all(np.all(np.isfinite(np.asarray(v))) for v in g.values())
    if mode == "cvar":  # the CVaR of a batch is at least its mean
        assert float(loss) >= float(plain) - 1e-6


@pytest.mark.slow
def test_the_pool_attack_maximises_the_named_cost():
    # at rest on the reference, so that the peak error is the disturbance's
    tc = tiny(
        robust={"mode": "minmax", "pool": 2, "attack_steps": 2, "attack_cost": "peak"},
        optim={"horizons": [[0, 0.1]]},
        base={"set": ["sim.x0=[1,0,0,1,0,0.5,0,0,0,0,0,0]"]},
    )
    run = Run(tc, jax.devices()[:2])
    assert RB._attack_cost(run, 0.1) is C.peak
    P = RB.refresh(run, run.u0, 0)
    start = Z.sample(P.dset, jax.random.fold_in(jax.random.key(0), 77), P.ctx.starts, P.ctx.cfg.x0.dtype)
    # the pool is the highest peaks among the sampled start and its ascent step: rank by rank, at
    # least the start's
    pool, first = np.sort(P.ctx.forward(P.points)), np.sort(P.ctx.forward(start))
    assert np.all(pool >= first - 1e-7) and pool[-1] > first[-1]


@pytest.mark.slow
def test_selection_on_the_validation_attack(tmp_path):
    from jaxsmc.tuner.loop import train

    tc = tiny(
        robust={"select": "attack", "val_starts": 2, "val_iters": 1, "attack_cost": "itae", "slack": 0.0},
        optim={"horizons": [[0, 0.1]], "steps": 4, "val_every": 2, "checkpoint_every": 2},
        base={"set": ["sim.x0=[1,0,0,1,0,0.5,0,0,0,0,0,0]"]},
    )
    run = Run(tc, jax.devices()[:2])
    res = train(run, tmp_path)
    rows = [r for r in res["history"] if r["val_total"] is not None]
    assert len(rows) == 2 and all(np.isfinite(r["val_worst"]) and r["val_worst"] > 0 for r in rows)
    # no limit, no cap, no failures: the best is the lowest worst case, the start's included
    w0 = RB.val_worst(run, run.u0)
    assert RB.val_worst(run, run.u0) == w0  # the same starts at every validation
    assert res["val"]["worst"] == min([w0] + [r["val_worst"] for r in rows])


def test_the_penalised_worst_case_has_known_answers():
    ok = {"total": 1.0, "chatter": 0.9, "failures": 0}
    f = lambda t, cap=0.95, slack=1.1: ES.penalised(2.0, 4.0, t, 1.0, cap, slack, 10.0)  # noqa: E731
    assert f(ok) == 0.5  # feasible: the worst case relative to the start's
    assert f({**ok, "chatter": 1.05}) == pytest.approx(0.5 + 10.0 * 0.1)
    assert f({**ok, "chatter": 1.05}, cap=0.0) == 0.5  # no cap: chattering free
    assert f({**ok, "total": 1.3}) == pytest.approx(0.5 + 10.0 * 0.2)
    assert f({**ok, "total": 1.3}, slack=0.0) == 0.5
    assert f({**ok, "failures": 2}) == pytest.approx(0.5 + 20.0)
    # the pool's weight mixes in the nominal cost: a quarter of 0.5 and three quarters of 1.0
    assert ES.penalised(2.0, 4.0, ok, 1.0, 0.95, 1.1, 10.0, weight=0.25) == pytest.approx(0.875)
    assert ES.penalised(float("inf"), 4.0, ok, 1.0, 0.95, 1.1, 10.0) == 1e30
    assert ES.penalised(float("nan"), 4.0, ok, 1.0, 0.95, 1.1, 10.0) == 1e30


def test_a_pool_refresh_keeps_its_size_the_new_points_and_the_costliest_old_ones():
    dset = Z.DisturbanceSet()
    old = Z.sample(dset, jax.random.key(1), 6, jnp.float32)
    new = Z.sample(dset, jax.random.key(2), 2, jnp.float32)
    costs = np.array([0.3, np.nan, 0.1, 0.5, 0.2, 0.4])  # a diverged point ranks first
    merged = ES.merge_pool(old, costs, new)
    assert merged.n == 6
    np.testing.assert_array_equal(merged.amp[..., :2], np.asarray(new.amp))
    np.testing.assert_array_equal(merged.amp[..., 2:], np.asarray(old.amp)[..., [1, 3, 5, 0]])


def _es_config(steps):
    return tiny(
        robust={**ES_MINMAX, "select": "attack", "val_starts": 2, "val_iters": 1},
        optim={"steps": steps, "val_every": 1},
        cost={"chatter_cap": 1.0},
        base={"set": ["sim.x0=[1,0,0,1,0,0.5,0,0,0,0,0,0]"]},
    )


@pytest.mark.slow
def test_cmaes_minmax_resumes_to_the_uninterrupted_result_and_never_returns_worse_than_its_start(
    tmp_path,
):
    from jaxsmc.tuner.cost import better

    run = Run(_es_config(3), jax.devices()[:2], log=lambda s: None)
    full = ES.cmaes_minmax(run, tmp_path / "full")
    hist = full["history"]
    assert [r["step"] for r in hist] == [1, 2, 3]
    assert all(np.isfinite(r["loss"]) and np.isfinite(r["val_worst"]) for r in hist)
    assert (tmp_path / "full/history.csv").read_text().splitlines()[0].endswith("pool_worst,sigma")
    # the result is the best validated mean, the start's validation included
    v0 = {**run.cost_of(run.u0, "val", 4, 0.5), "worst": RB.val_worst(run, run.u0)}
    assert not better(v0, full["val"], 1.0, 1.1 * v0["total"])
    # two generations, then a third from the checkpoint: the same history and result
    ES.cmaes_minmax(Run(_es_config(2), jax.devices()[:2], log=lambda s: None), tmp_path / "part")
    again = ES.cmaes_minmax(
        Run(_es_config(3), jax.devices()[:2], log=lambda s: None), tmp_path / "part", resume=True
    )
    strip = lambda h: [{k: v for k, v in r.items() if k != "wall_s"} for r in h]  # noqa: E731
    assert strip(again["history"]) == strip(hist)
    assert all(np.array_equal(np.asarray(again["u"][k]), np.asarray(full["u"][k])) for k in full["u"])
