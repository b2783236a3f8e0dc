"""Counter-based measurement noise (jaxsmc.dynamics.noise): its distribution and addressing."""

import jax.numpy as jnp
import numpy as np


def test_counter_noise_is_standard_normal_and_position_free():
    from jaxsmc.dynamics import noise

    seeds = jnp.arange(5000, dtype=jnp.uint32)
    z = np.asarray(noise.normal(seeds, 17, 12, jnp.float64))
    assert abs(z.mean()) < 0.01 and abs(z.std() - 1) < 0.01
    part = np.asarray(noise.normal(seeds[100:110], 17, 12, jnp.float64))
    np.testing.assert_array_equal(part, z[:, 100:110])
    other = np.asarray(noise.normal(seeds, 18, 12, jnp.float64))
    assert abs(np.corrcoef(z.ravel(), other.ravel())[0, 1]) < 0.02
