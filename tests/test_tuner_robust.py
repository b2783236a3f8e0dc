"""Robust tuning: the CVaR loss's known answer and gradient weights, the config's [robust]
section, and one step of each robust mode on a tiny config."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from tiny_tuning import tiny

from jaxsmc.robust import costs as C
from jaxsmc.robust import sets as Z
from jaxsmc.sim.config import ConfigError
from jaxsmc.tuner import robust as RB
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
        ({"select": "worst"}, "robust.select: expected 'val' or 'attack'"),
        ({"slack": 0.5}, "robust.slack: 0 (off) or a factor of at least 1"),
        ({"val_starts": 0}, "robust.val_starts"),
        ({"val_iters": 1.5}, "robust.val_iters: expected an integer"),
        ({"select": "attack", "set": "no_such_set.toml"}, "does not exist"),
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
