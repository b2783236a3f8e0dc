"""Reference trajectories (jaxsmc.control.references): exact values and derivatives."""

import jax.numpy as jnp
import numpy as np

import jaxsmc


def test_reference_derivatives_are_exact():
    ref = jaxsmc.control.references.Helix(
        radius=jnp.float64(2.0), omega=jnp.float64(0.5), climb=jnp.float64(0.3), psi=jnp.float64(0.1)
    )
    t = jnp.float64(1.3)
    r, dr, ddr = jaxsmc.control.references.at(ref, t)
    np.testing.assert_allclose(r, [2 * np.cos(0.65), 2 * np.sin(0.65), 0.39, 0.1], rtol=1e-14)
    np.testing.assert_allclose(dr, [-np.sin(0.65), np.cos(0.65), 0.3, 0.0], rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(
        ddr, [-0.5 * np.cos(0.65), -0.5 * np.sin(0.65), 0.0, 0.0], rtol=1e-14, atol=1e-15
    )
    f8 = jaxsmc.control.references.FigureEight(
        amplitude=jnp.float64(1.0), omega=jnp.float64(1.0), height=jnp.float64(1.0), psi=jnp.float64(0.0)
    )
    _, dr8, ddr8 = jaxsmc.control.references.at(f8, t)
    np.testing.assert_allclose(ddr8[:2], [-np.sin(1.3), -2 * np.sin(2.6)], rtol=1e-13)
