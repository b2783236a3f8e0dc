"""The quadrotor of eq. (1) (jaxsmc.dynamics.quadrotor): properties with known answers."""

import jax.numpy as jnp
import numpy as np

import jaxsmc


def _plant(raw):
    return jaxsmc.build(raw, np.float64).plant


def test_hover_is_an_equilibrium_of_the_plant(paper_raw):
    p = _plant(paper_raw)
    x = jnp.zeros(12).at[4].set(1.0)
    U = jnp.array([p.m * p.g, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(np.asarray(jaxsmc.dynamics.quadrotor.dynamics(x, U, jnp.zeros(6), p)), 0.0)
