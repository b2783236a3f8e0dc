"""The plant stage (jaxsmc.dynamics.plant): the quadrotor's interface and its tracked rows."""

import jax.numpy as jnp
import numpy as np

import jaxsmc
from jaxsmc import registry
from jaxsmc.dynamics.plant import Quadrotor, tracked_rows


def test_the_quadrotor_stage_is_eq_1_and_tracks_the_six_positions_and_angles(paper_raw):
    q = registry.PLANTS["quadrotor"]
    assert isinstance(q, Quadrotor) and len(q.state_names) == 12 and len(q.input_names) == 4
    assert [q.state_names[i] for i in q.tracked] == ["x", "y", "z", "phi", "theta", "psi"]
    x = jnp.arange(24.0).reshape(12, 2)  # (state, batch)
    np.testing.assert_array_equal(
        np.asarray(tracked_rows(q, q.observe(x))), np.arange(24.0).reshape(12, 2)[::2]
    )
    p = jaxsmc.build(paper_raw, np.float64).plant
    x1 = jnp.linspace(-0.5, 0.5, 12)
    U, d = jnp.asarray([25.0, 0.1, -0.1, 0.02]), jnp.full(6, 0.3)
    np.testing.assert_array_equal(
        np.asarray(q.rhs(x1, U, d, p)), np.asarray(jaxsmc.dynamics.quadrotor.dynamics(x1, U, d, p))
    )
    np.testing.assert_allclose(
        np.asarray(q.vjp_rhs(x1, U, d, p)), np.asarray(q.rhs(x1, U, d, p)), rtol=1e-14, atol=1e-14
    )


def test_the_scenario_hooks_of_a_plant_have_known_answers():
    """``rest_state``: at rest, level, at the position with the yaw, in the x0 layout;
    ``scaled``: mass, principal inertias and drags times 1 + delta."""
    plant = Quadrotor()
    pos = jnp.asarray([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]])
    x0 = np.asarray(plant.rest_state(pos, jnp.asarray([0.5, -0.5])))
    expect = np.zeros((12, 2))
    expect[[0, 2, 4]] = np.asarray(pos)
    expect[10] = [0.5, -0.5]
    np.testing.assert_array_equal(x0, expect)
    p = jaxsmc.build(jaxsmc.load("paper"), np.float64).plant
    q = plant.scaled(p, 0.5, jnp.asarray([0.1, 0.2, 0.3]), 1.0)
    np.testing.assert_allclose([q.m, q.Jx, q.Jy, q.Jz], [p.m * 1.5, p.Jx * 1.1, p.Jy * 1.2, p.Jz * 1.3])
    np.testing.assert_allclose(q.K, 2 * np.asarray(p.K))
    assert q.g == p.g and q.Jr == p.Jr
