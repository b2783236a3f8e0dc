"""Streamed metrics (jaxsmc.sim.metrics): known answers of the accumulator on synthetic signals."""

import jax.numpy as jnp
import numpy as np

from jaxsmc.sim import metrics as M
from jaxsmc.tuner import tuning as TU


def _stream(e, U, dt=1e-3, tol=0.02, cutoff=20.0, tv_from=0.0):
    mp = M.MetricParams(jnp.float64(tol), jnp.float64(cutoff), jnp.float64(tv_from))
    acc = M.init(jnp.asarray(U[0]), jnp.float64)
    for k in range(len(e)):
        acc = M.update(
            acc, jnp.float64(k), k * dt, jnp.asarray(e[k]), jnp.asarray(U[k]), jnp.bool_(True), mp, dt
        )
    return M.finalize(acc, jnp.bool_(False), jnp.inf, dt, jnp.zeros(6))


def test_chattering_index_from_a_start_time():
    # U: a ramp of slope 1 until 1 s, then a 250 Hz square wave of amplitude 0.5 sampled at 1 kHz
    dt, n = 1e-3, 3000
    t = np.arange(n) * dt
    sq = 0.5 * np.sign(np.sin(2 * np.pi * 250 * t + 0.1))
    u = np.where(t < 1.0, t, 1.0 + sq)
    U = np.stack([u, u, u, u], 1)
    e = np.zeros((n, 6))
    full = np.asarray(_stream(e, U).tv_rate)
    late = np.asarray(_stream(e, U, tv_from=1.5).tv_rate)
    expect_full = np.sum(np.abs(np.diff(u))) / (n * dt)
    expect_late = np.sum(np.abs(np.diff(u))[t[1:] >= 1.5]) / (np.sum(t >= 1.5) * dt)
    np.testing.assert_allclose(full, expect_full, rtol=1e-9)
    np.testing.assert_allclose(late, expect_late, rtol=1e-9)
    assert late[0] > 1.4 * full[0]  # the ramp's slow variation no longer dilutes the index


def test_chattering_of_a_long_rollout_estimated_from_a_short_one():
    """tv_head + tv_rate continued: a 2 s stream predicts the 5 s stream's index (steady tail)."""
    dt = 1e-3

    def stream(n):
        t = np.arange(n) * dt
        u = np.where(t < 0.5, 10.0 * t, 5.0 + 0.5 * np.sign(np.sin(2 * np.pi * 250 * t + 0.1)))
        return np.stack([u, 2 * u, u, u], 1), np.zeros((n, 6))

    U, e = stream(2000)
    short = _stream(e, U, tv_from=1.0)
    head = np.sum(np.abs(np.diff(U, axis=0))[np.arange(1, 2000) * dt < 1.0], axis=0)
    np.testing.assert_allclose(np.asarray(short.tv_head), head, rtol=1e-9)
    U5, e5 = stream(5000)
    full5 = np.asarray(_stream(e5, U5).tv_rate)
    np.testing.assert_allclose(np.asarray(TU.chatter_estimate(short, 1.0, 5.0)), full5, rtol=2e-3)
    # the short rollout's own index is far from the long one's (its transient weighs 2.5x more),
    # and with t_c = 0 the estimate is that own index
    own = _stream(e, U)
    assert np.all(np.abs(np.asarray(own.tv_rate) / full5 - 1) > 0.03)
    np.testing.assert_allclose(
        np.asarray(TU.chatter_estimate(own, 0.0, 5.0)), np.asarray(own.tv_rate), rtol=1e-12
    )


def test_metrics_known_answers():
    dt, n = 1e-3, 4000
    t = np.arange(n) * dt
    e = np.exp(-t)[:, None] * np.ones(6)
    U = np.stack([np.sin(2 * np.pi * 2 * t), np.sin(2 * np.pi * 250 * t), np.zeros(n), t], 1)
    m = _stream(e, U)
    # |e| = exp(-t) < 0.02 from t = ln 50 on
    np.testing.assert_allclose(np.asarray(m.conv_time), np.log(50.0), atol=dt)
    np.testing.assert_allclose(np.asarray(m.iae), 1 - np.exp(-4.0), rtol=2e-3)
    # total variation of sin(2 pi f t) is 4 f per second (250 Hz is sampled at its peaks);
    # of a ramp, its slope
    np.testing.assert_allclose(np.asarray(m.tv_rate)[[0, 1, 3]], [8.0, 1000.0, 1.0], rtol=5e-3)
    hf = np.asarray(m.hf_share)
    assert hf[0] < 0.02 and hf[1] > 0.9
