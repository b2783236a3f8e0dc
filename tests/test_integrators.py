"""The fixed-step integrators (jaxsmc.sim.integrators): their order of convergence."""

import jax
import jax.numpy as jnp
import numpy as np

import jaxsmc
from jaxsmc.sim.integrators import euler, rk4


def _plant(raw):
    return jaxsmc.build(raw, np.float64).plant


def _open_loop(integrator, dt, p, T=1.0):
    U = jnp.array([26.0, 0.02, -0.01, 0.005])
    rhs = lambda t, x: jaxsmc.dynamics.quadrotor.dynamics(x, U, 0.3 * jnp.sin(2.0 * t) * jnp.ones(6), p)  # noqa: E731
    x0 = jnp.array([0.1, 0.2, -0.1, 0.0, 1.0, 0.1, 0.05, 0.1, -0.05, 0.0, 0.1, 0.2])
    n = round(T / dt)

    def body(x, k):
        return integrator(rhs, k * dt, x, dt), None

    return jax.lax.scan(body, x0, jnp.arange(n, dtype=jnp.float64))[0]


def test_rk4_is_fourth_order_and_euler_first(paper_raw):
    p = _plant(paper_raw)
    exact = _open_loop(rk4, 1e-4, p)
    err = [float(jnp.max(jnp.abs(_open_loop(rk4, dt, p) - exact))) for dt in (0.04, 0.02, 0.01)]
    ratios = [err[0] / err[1], err[1] / err[2]]
    assert all(14.0 < r < 18.0 for r in ratios), ratios
    err_e = [float(jnp.max(jnp.abs(_open_loop(euler, dt, p) - exact))) for dt in (0.02, 0.01)]
    assert 1.8 < err_e[0] / err_e[1] < 2.2
