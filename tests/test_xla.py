"""The XLA speed tactics and hand-written derivatives (jaxsmc._xla): each equals the plain
expression it stands for, in value and in both derivative modes."""

import jax
import jax.numpy as jnp
import numpy as np

import jaxsmc
from jaxsmc._xla import quadrotor_vjp
from jaxsmc._xla.tactics import cotangent_once, keep, sincos


def _eq1(x, U, d, p):
    """Eq. (1) written out with jnp's own sin and cos, differentiated by JAX: the reference for the
    plant's hand-written backward pass."""
    _, vx, _, vy, _, vz, phi, dphi, th, dth, psi, dpsi = x
    s, c = jnp.sin, jnp.cos
    T = U[0] / p.m
    return jnp.stack(
        [
            vx,
            (c(phi) * s(th) * c(psi) + s(phi) * s(psi)) * T - p.K[0] / p.m * vx + d[0],
            vy,
            (c(phi) * s(th) * s(psi) - s(phi) * c(psi)) * T - p.K[1] / p.m * vy + d[1],
            vz,
            c(phi) * c(th) * T - p.g - p.K[2] / p.m * vz + d[2],
            dphi,
            (p.Jy - p.Jz) / p.Jx * dth * dpsi
            + p.Jr / p.Jx * p.Omega_r * dth
            + U[1] / p.Jx
            - p.K[3] / p.Jx * dphi
            + d[3],
            dth,
            (p.Jz - p.Jx) / p.Jy * dphi * dpsi
            - p.Jr / p.Jy * p.Omega_r * dphi
            + U[2] / p.Jy
            - p.K[4] / p.Jy * dth
            + d[4],
            dpsi,
            (p.Jx - p.Jy) / p.Jz * dphi * dth + U[3] / p.Jz - p.K[5] / p.Jz * dpsi + d[5],
        ]
    )


def test_plant_backward_pass_equals_autodiff_of_eq1(paper_raw):
    """The hand-written VJP of the plant (state, inputs, disturbance and every physical parameter)
    equals JAX's VJP of eq. (1): per-scenario parameters (a batch of 5, ``model`` family) and a
    single unbatched scenario with a spinning rotor (Omega_r != 0)."""
    import dataclasses

    from jaxsmc.batch import families
    from jaxsmc.batch import scenarios as S

    cfg = jaxsmc.build(paper_raw, np.float64)
    batched = S.apply(cfg, S.sample(S.split_key(0, "test"), families.load_spec("model"), 5)).plant
    single = dataclasses.replace(cfg.plant, Omega_r=jnp.asarray(30.0, jnp.float64))
    rng = np.random.default_rng(0)
    for p, batch in ((batched, (5,)), (single, ())):
        x = jnp.asarray(rng.normal(size=(12, *batch)))
        hover = jnp.asarray([9.0, 0, 0, 0]).reshape((4,) + (1,) * len(batch))
        U = jnp.asarray(rng.normal(size=(4, *batch))) + hover
        d = jnp.asarray(rng.normal(size=(6, *batch)))
        G = jnp.asarray(rng.normal(size=(12, *batch)))
        y, vjp = jax.vjp(quadrotor_vjp.dynamics, x, U, d, p)
        y_ref, vjp_ref = jax.vjp(_eq1, x, U, d, p)
        np.testing.assert_allclose(np.asarray(y), np.asarray(y_ref), rtol=0, atol=1e-13)
        for a, b in zip(jax.tree.leaves(vjp(G)), jax.tree.leaves(vjp_ref(G)), strict=True):
            assert a.shape == b.shape
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-12, atol=1e-13)


def test_sincos_matches_libm():
    for dtype, tol in ((np.float64, 2.5e-16), (np.float32, 1.2e-7)):
        x = np.concatenate([np.linspace(-30, 30, 100001), np.linspace(-4e4, 4e4, 50001)]).astype(dtype)
        s, c = jax.jit(sincos)(jnp.asarray(x))
        assert s.dtype == dtype
        np.testing.assert_allclose(np.asarray(s), np.sin(x.astype(np.float64)), rtol=0, atol=tol)
        np.testing.assert_allclose(np.asarray(c), np.cos(x.astype(np.float64)), rtol=0, atol=tol)
        # non-finite inputs give NaN, as libm does (NaN takes the division by two, not by one)
        s, c = jax.jit(sincos)(jnp.asarray([np.nan, np.inf, -np.inf], dtype))
        assert np.isnan(np.asarray(s)).all() and np.isnan(np.asarray(c)).all()


def test_cotangent_once_is_the_identity_in_value_and_both_derivative_modes():
    x = jnp.asarray([[-2.0, 0.0, 3.5], [1e-30, -7.0, 4.0]])
    t = jnp.asarray([[1.0, -2.0, 0.5], [3.0, 0.0, -1.0]])
    f = lambda v: jnp.sin(cotangent_once(v)) * v  # noqa: E731
    y, jt = jax.jvp(f, (x,), (t,))
    _, vjp = jax.vjp(f, x)
    ref_y, ref_jt = jax.jvp(lambda v: jnp.sin(v) * v, (x,), (t,))
    np.testing.assert_array_equal(np.asarray(cotangent_once(x)), np.asarray(x))
    np.testing.assert_array_equal(np.asarray(y), np.asarray(ref_y))
    np.testing.assert_allclose(np.asarray(jt), np.asarray(ref_jt), rtol=1e-15)
    ref_vjp = jax.vjp(lambda v: jnp.sin(v) * v, x)[1]
    np.testing.assert_allclose(np.asarray(vjp(t)[0]), np.asarray(ref_vjp(t)[0]), rtol=1e-15)


def test_keep_is_where_in_value_and_gradient():
    valid = jnp.asarray([True, False, True])
    new = (jnp.asarray([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]), jnp.asarray([7.0, 8.0, 9.0]))
    old = (jnp.zeros((2, 3)), -jnp.ones(3))
    got = keep(valid, new, old)
    ref = jax.tree.map(lambda a, b: jnp.where(valid, a, b), new, old)
    for a, b in zip(got, ref):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    f = lambda fn, n: jnp.sum(fn(n)[0] ** 2) + jnp.sum(fn(n)[1] ** 3)  # noqa: E731
    g = jax.grad(lambda n: f(lambda m: keep(valid, m, old), n))(new)
    g_ref = jax.grad(lambda n: f(lambda m: jax.tree.map(lambda a, b: jnp.where(valid, a, b), m, old), n))(new)
    for a, b in zip(g, g_ref):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert float(g[1][1]) == 0.0 and float(g[1][0]) == 3.0 * 7.0**2


def test_rollout_gradient_is_the_same_with_and_without_the_hand_vjp(paper_raw):
    """The adjoint's hand_vjp switch changes no value and no derivative of a whole rollout."""
    from jaxsmc.sim.adjoint import Checkpointed

    cfg = jaxsmc.build(jaxsmc.load("paper", overrides=["sim.T=0.2"]), np.float64)

    def cost(lam1, hand):
        c = cfg.__class__(**{**cfg.__dict__, "gains": cfg.gains.replace(lam1=lam1)})
        res = jaxsmc.rollout(c, store=False, adjoint=Checkpointed(segment=20, hand_vjp=hand))
        return jnp.sum(res.metrics.ise)

    v1, g1 = jax.value_and_grad(cost)(cfg.gains.lam1, True)
    v0, g0 = jax.value_and_grad(cost)(cfg.gains.lam1, False)
    assert float(v1) == float(v0)
    np.testing.assert_allclose(np.asarray(g1), np.asarray(g0), rtol=1e-10, atol=0)
    assert np.all(np.asarray(g1) != 0.0)


def _desaturation_inputs(kind, rng, n):
    """Allocation parts ``(mean, d, q)`` of ``n`` commands: random ones, and the ties a rollout
    meets (pure roll: two rotors share each extreme of d; hover: all four, no yaw)."""
    mean = rng.uniform(-2.0, 14.0, n)
    if kind == "random":
        d, q = [rng.normal(0.0, 4.0, n) for _ in range(4)], rng.normal(0.0, 3.0, n)
    elif kind == "roll":
        a = rng.normal(0.0, 6.0, n)
        d, q = [a, -a, -a, a], np.where(rng.random(n) < 0.3, 0.0, rng.normal(0.0, 3.0, n))
    else:
        d, q = [np.zeros(n)] * 4, np.zeros(n)
    return jnp.asarray(mean), [jnp.asarray(v) for v in d], jnp.asarray(q)


def _desaturation_loss(core, *args):
    """Value and gradient (every input) of a nonlinear function of every output of ``core``."""

    def f(mean, d, q, lo, hi):
        T, c, f_, alpha = core(mean, d, q, lo, hi)
        rot = sum((i + 1.0) * jnp.sin(t) for i, t in enumerate(T))
        return jnp.sum(rot + 3.0 * c**2 + 5.0 * jnp.cos(f_) + 7.0 * alpha * mean)

    return jax.value_and_grad(f, argnums=(0, 1, 2, 3, 4))(*args)


def test_sequential_desaturation_backward_equals_autodiff():
    """The hand-written VJP of the sequential desaturation (jaxsmc._xla.desaturation_vjp) equals
    JAX's VJP of the plain scheme in every input, the thrust limits included (scalar and per
    scenario), on random commands, saturated or not, and at the ties of pure roll and hover."""
    from jaxsmc._xla import desaturation_vjp
    from jaxsmc.dynamics import rotors

    rng = np.random.default_rng(0)
    n = 4000
    limits = (
        (jnp.asarray(0.12), jnp.asarray(12.25)),
        (jnp.asarray(rng.uniform(0.0, 1.0, n)), jnp.asarray(rng.uniform(6.0, 14.0, n))),
    )
    for kind in ("random", "roll", "hover"):
        mean, d, q = _desaturation_inputs(kind, rng, n)
        for lo, hi in limits:
            v, g = _desaturation_loss(desaturation_vjp.sequential, mean, d, q, lo, hi)
            v_ref, g_ref = _desaturation_loss(rotors.sequential, mean, d, q, lo, hi)
            assert float(v) == float(v_ref)
            for a, b in zip(jax.tree.leaves(g), jax.tree.leaves(g_ref)):
                np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-12, atol=1e-12)
        if kind == "random":  # the three pieces of the scheme are all visited
            T, c, f_, alpha = rotors.sequential(mean, d, q, *limits[0])
            assert np.any(np.asarray(f_) < 1) and np.any(np.asarray(c) != np.asarray(mean))
            assert np.any(np.asarray(alpha) < 1) and np.any(np.asarray(alpha) == 1)


def test_rotor_rollout_gradient_is_the_same_with_and_without_the_hand_vjps():
    """paper-rotors with the paper gains (the rotors saturate from t = 0): the adjoint's hand_vjp
    switch (hand-written backward passes of the plant and of the sequential desaturation) changes
    no value and no derivative of a whole rollout, and forward mode agrees with both."""
    from jaxsmc.dynamics.actuators import Rotors
    from jaxsmc.sim.adjoint import Checkpointed, ForwardMode

    # the adjoint sets the switch either way, whatever the config's actuator had
    assert ForwardMode().actuator(Rotors().with_hand_vjp()).hand_vjp is False
    assert Checkpointed().actuator(Rotors()).hand_vjp is True
    raw = jaxsmc.load("paper-rotors", overrides=["sim.T=0.2"], gains_file="tuning/gains/paper.toml")
    cfg = jaxsmc.build(raw, np.float64)
    sat = jaxsmc.rollout(cfg).traj
    assert np.any(np.asarray(sat.actuator["saturated"]))

    def cost(lam1, adjoint):
        c = cfg.__class__(**{**cfg.__dict__, "gains": cfg.gains.replace(lam1=lam1)})
        m = jaxsmc.rollout(c, store=False, adjoint=adjoint).metrics
        return jnp.sum(m.ise) + 1e-4 * jnp.sum(m.tv_rate)

    v1, g1 = jax.value_and_grad(cost)(cfg.gains.lam1, Checkpointed(segment=20, hand_vjp=True))
    v0, g0 = jax.value_and_grad(cost)(cfg.gains.lam1, Checkpointed(segment=20, hand_vjp=False))
    assert float(v1) == float(v0)
    np.testing.assert_allclose(np.asarray(g1), np.asarray(g0), rtol=1e-9, atol=0)
    assert np.all(np.asarray(g1) != 0.0)
    e = jnp.zeros(6).at[3].set(1.0)
    _, jvp = jax.jvp(lambda v: cost(v, ForwardMode()), (cfg.gains.lam1,), (e,))
    np.testing.assert_allclose(float(jvp), float(g1[3]), rtol=1e-9)
