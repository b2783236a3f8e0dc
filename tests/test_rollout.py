"""Rollout (jaxsmc.sim.rollout): batching, gradients, compilation, divergence handling."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

import jaxsmc
from jaxsmc.sim import metrics as M


def _cfg(overrides=(), surface=None, dtype=np.float64):
    return jaxsmc.build(jaxsmc.load("paper", overrides=list(overrides), surface=surface), dtype)


def test_vmap_equals_one_by_one():
    base = _cfg(["sim.T=1"])
    amps = jnp.array([0.0, 0.7, 1.5, 3.0])
    batched = jax.vmap(
        lambda a: (
            jaxsmc.rollout(
                jax.tree.map(lambda x: x, base).__class__(
                    **{
                        **base.__dict__,
                        "disturbance": jaxsmc.dynamics.disturbances.Sine(a, base.disturbance.omega),
                    }
                ),
                store=False,
            ).metrics
        )
    )
    mb = jax.jit(batched)(amps)
    for i, a in enumerate(amps):
        cfg = _cfg(["sim.T=1", f"disturbance.amplitude={float(a)}"])
        mi = jaxsmc.simulate(cfg, store=False).metrics
        for name, v in zip(M.Metrics._fields, mi):
            np.testing.assert_allclose(
                np.asarray(getattr(mb, name))[i], np.asarray(v), rtol=1e-10, atol=1e-12, err_msg=name
            )


def test_store_false_and_decimate_give_the_same_metrics():
    cfg = _cfg(["sim.T=1"])
    full = jaxsmc.simulate(cfg)
    lean = jaxsmc.simulate(cfg, store=False)
    dec = jaxsmc.simulate(cfg, decimate=10)
    assert lean.traj is None
    for a, b, c in zip(full.metrics, lean.metrics, dec.metrics):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
        np.testing.assert_array_equal(np.asarray(a), np.asarray(c))
    np.testing.assert_array_equal(np.asarray(dec.traj.x), np.asarray(full.traj.x)[::10])


def test_gradients_wrt_plant_and_lambda_equal_finite_differences_on_the_smooth_loop():
    """With the smooth surrogate laws the closed loop is a smooth function of its parameters: the
    reverse-mode gradient of the ISE with respect to the mass and λ1 equals central finite
    differences; with the exact laws the gradient is finite and the mass's has the same sign."""
    from jaxsmc.control import surrogates

    base = _cfg(["sim.T=0.3"])

    def cost(m, lam1, ops):
        c = dataclasses.replace(
            base, plant=dataclasses.replace(base.plant, m=m), gains=base.gains.replace(lam1=lam1), ops=ops
        )
        met = jaxsmc.rollout(c, store=False).metrics
        return jnp.sum(met.ise) + 1e-4 * jnp.sum(met.tv_rate)

    m0, l0 = base.plant.m, base.gains.lam1
    smooth = surrogates.make("smooth")
    gm, gl = jax.jit(jax.grad(cost, argnums=(0, 1)), static_argnums=2)(m0, l0, smooth)
    h = 1e-5
    fd_m = (cost(m0 + h, l0, smooth) - cost(m0 - h, l0, smooth)) / (2 * h)
    e0 = jnp.zeros(6).at[0].set(1.0)
    fd_l = (cost(m0, l0 + h * 100 * e0, smooth) - cost(m0, l0 - h * 100 * e0, smooth)) / (2 * h * 100)
    np.testing.assert_allclose(float(gm), float(fd_m), rtol=1e-4)
    np.testing.assert_allclose(float(gl[0]), float(fd_l), rtol=1e-4)
    ge, gle = jax.jit(jax.grad(cost, argnums=(0, 1)), static_argnums=2)(m0, l0, surrogates.EXACT)
    assert np.isfinite(float(ge)) and np.all(np.isfinite(np.asarray(gle)))
    assert np.sign(float(ge)) == np.sign(float(gm)) != 0


def test_second_call_does_not_recompile():
    cfg1 = _cfg(["sim.T=0.3"])
    jaxsmc.simulate(cfg1)
    n = jaxsmc.simulate._cache_size()
    cfg2 = _cfg(["sim.T=0.3", "disturbance.amplitude=2", "gains.lam1=[1,2,3,4,5,6]", "plant.m=3"])
    jaxsmc.simulate(cfg2)
    assert jaxsmc.simulate._cache_size() == n


def test_divergence_is_detected_frozen_and_finite():
    res = jaxsmc.simulate(_cfg(["sim.T=1"], surface="lsmc"))
    m = res.metrics
    assert bool(m.diverged)
    t_div = float(m.t_div)
    assert 0.2 < t_div < 0.3
    for leaf in jax.tree.leaves(res.traj) + jax.tree.leaves(m._replace(t_div=jnp.zeros(()))):
        assert np.all(np.isfinite(np.asarray(leaf)))
    valid = np.asarray(res.traj.valid)
    k = int(np.argmin(valid))
    assert not valid[k:].any() and valid[:k].all()
    np.testing.assert_allclose(np.asarray(res.traj.t)[k], t_div)
    x = np.asarray(res.traj.x)
    np.testing.assert_array_equal(x[k + 1 :], np.broadcast_to(x[k + 1], x[k + 1 :].shape))
    assert not bool(np.any(np.asarray(m.converged)))


def test_float32_runs_and_converges():
    res = jaxsmc.simulate(_cfg(dtype=np.float32))
    assert res.traj.x.dtype == np.float32
    assert not bool(res.metrics.diverged)
    assert bool(np.all(np.asarray(res.metrics.converged)))
