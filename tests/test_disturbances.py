"""External disturbances (jaxsmc.dynamics.disturbances): known values, the gust's statistics."""

import jax.numpy as jnp
import numpy as np

from jaxsmc.dynamics.disturbances import Sine, Steps, Sum


def test_sine_steps_and_their_sum_have_known_values():
    sine = Sine(jnp.float64(2.0), jnp.float64(3.0))
    np.testing.assert_array_equal(np.asarray(sine(0.5)), np.full(6, 2.0 * np.sin(1.5)))
    steps = Steps(time=jnp.asarray([[1.0, 2.0]] * 6), size=jnp.asarray([[0.5, -2.0]] * 6))
    for t, want in ((0.99, 0.0), (1.0, 0.5), (1.5, 0.5), (2.0, -1.5), (9.0, -1.5)):
        np.testing.assert_array_equal(np.asarray(steps(t)), np.full(6, want), err_msg=str(t))
    both = Sum((sine, steps))
    state = both.init(jnp.float64, ())
    assert state == ((), ()) and both.advance(state, 0, 1e-3) == ((), ())
    np.testing.assert_allclose(np.asarray(both(1.5, state)), np.full(6, 2.0 * np.sin(4.5) + 0.5), rtol=1e-15)


def test_gust_is_stationary_with_its_sigma():
    from jaxsmc.dynamics.disturbances import Gust

    B = 400
    g = Gust(sigma=np.full((3, B), 0.5), tau=np.full(B, 2.0), seed=np.arange(B, dtype=np.uint32))
    s = g.init(np.float64, (B,))
    vals = []
    for k in range(2000):
        s = g.advance(s, k, 0.01)
        vals.append(np.asarray(s))
    v = np.stack(vals)
    assert abs(np.std(v) - 0.5) < 0.02
    # correlation time: autocorrelation at lag tau is exp(-1)
    lag = 200
    r = np.mean(v[lag:] * v[:-lag]) / np.mean(v * v)
    assert abs(r - np.exp(-1)) < 0.05
