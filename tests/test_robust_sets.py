"""The disturbance set: projection into the bounds (|d| <= D and |d'| <= D' checked on a dense
time grid), the unit-box coordinates, the set's TOML validation."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsmc.robust import set_toml
from jaxsmc.robust import sets as Z
from jaxsmc.sim.config import ConfigError

SET = Z.DisturbanceSet(K=3, J=2, D=(1.0, 0.5, 2.0, 0.3, 0.3, 0.1), D_rate=(3.0, 1.0, 0.5, 2.0, 2.0, 1.0))


def _wild(dset, n, key=0):
    """Points far outside the set: every coordinate drawn in ten times its box, negative too."""
    lo, hi = dset.box()
    ks = jax.random.split(jax.random.key(key), len(Z.FLOATS))
    f = {
        k: jnp.asarray(
            lo[k][..., None]
            + (hi[k] - lo[k] + 1.0)[..., None]
            * jax.random.uniform(kk, np.shape(lo[k]) + (n,), minval=-10, maxval=10)
        )
        for k, kk in zip(Z.FLOATS, ks)
    }
    return Z.Point(**f, seed=jnp.arange(n, dtype=jnp.uint32))


def _d_and_rate(dset, p, T=6.0, n=6001):
    """d(t) on a dense grid and its finite-difference derivative, (6, n, B)."""
    dist = Z.disturbance(dset, p, jnp.float64)
    t = jnp.linspace(0.0, T, n)
    state = dist.init(jnp.float64, p.seed.shape)
    d = np.asarray(jax.vmap(lambda s: dist(s, state))(t))  # (n, 6, B)
    rate = np.diff(d, axis=0) / float(t[1] - t[0])
    return np.moveaxis(d, 0, 1), np.moveaxis(rate, 0, 1)


def test_projection_puts_wild_points_inside_every_bound():
    p = Z.project(SET, _wild(SET, 64))
    b = Z.bounds_of(SET, p)
    D, R = np.asarray(SET.D)[:, None], np.asarray(SET.D_rate)[:, None]
    assert np.all(b["level"] <= D) and np.all(b["slope"] <= R)
    lo, hi = SET.box()
    for k in Z.FLOATS:
        v = np.asarray(getattr(p, k))
        assert np.all(v >= lo[k][..., None]) and np.all(v <= hi[k][..., None]), k
    d, rate = _d_and_rate(SET, p)
    assert np.all(np.abs(d) <= D[:, None] * (1 + 1e-12))
    assert np.all(np.abs(rate) <= R[:, None] * (1 + 1e-6))  # finite differences of a C0 ramp
    # the bounds are tight: a retracted channel sits on one of its two constraints
    on = np.isclose(b["level"], D, rtol=1e-9) | np.isclose(b["slope"], R, rtol=1e-9)
    assert on.mean() > 0.9


def test_projection_keeps_points_inside_and_samples_are_inside():
    p = Z.sample(SET, jax.random.key(3), 32, jnp.float64)
    q = Z.project(SET, p)
    for k in Z.FLOATS:
        np.testing.assert_allclose(
            np.asarray(getattr(q, k)), np.asarray(getattr(p, k)), rtol=1e-12, atol=1e-15
        )


def test_ramp_is_a_linear_rise_of_the_documented_time():
    r = Z.Ramps(jnp.full((6, 1), 1.0), jnp.full((6, 1), 0.6), jnp.asarray(0.2))
    np.testing.assert_allclose(np.asarray(r(0.99)), 0.0)
    np.testing.assert_allclose(np.asarray(r(1.1)), 0.3)
    np.testing.assert_allclose(np.asarray(r(1.5)), 0.6)
    assert SET.tau == pytest.approx(max(d / r for d, r in zip(SET.D, SET.D_rate)))


def test_unit_box_round_trip():
    p = Z.sample(SET, jax.random.key(1), 8, jnp.float64)
    u = Z.to_unit(SET, p)
    assert u.shape == (SET.dim(), 8) and u.min() >= 0 and u.max() <= 1
    q = Z.from_unit(SET, u, p.seed, np.float64)
    for k in Z.FLOATS:
        np.testing.assert_allclose(
            np.asarray(getattr(q, k)), np.asarray(getattr(p, k)), rtol=1e-12, atol=1e-14
        )


def test_set_toml_round_trip_and_flags():
    s = set_toml.from_dict(SET.to_toml())
    assert s.D == SET.D and s.tau == pytest.approx(SET.tau) and s.K == 3 and s.J == 2
    t = set_toml.with_flags(Z.DisturbanceSet(), D=2.0, omega=(1.0, 2.0))
    assert t.D == (2.0,) * 6 and t.omega == (1.0, 2.0) and t.tau == pytest.approx(2.0 / 3.0)
    assert dataclasses.replace(t) == t


@pytest.mark.parametrize(
    "raw, needle",
    [
        ({"disturbance": {"omega": [3.0, 1.0]}}, "disturbance.omega: min 3 > max 1"),
        (
            {"disturbance": {"D": -1.0}},
            "disturbance.D[0]: -1 is out of range; expected 6 numbers in [0, inf)",
        ),
        (
            {"disturbance": {"D_rate": 0.0}},
            "disturbance.D_rate[0]: 0 is out of range; expected 6 numbers in (0, inf)",
        ),
        ({"disturbance": {"K": 2.5}}, "disturbance.K: expected a whole number in [0, 16], got 2.5"),
        ({"model": {"mass": [0.2, -0.2]}}, "model.mass: min 0.2 > max -0.2"),
        (
            {"initial": {"angle": [-2.0, 0.0]}},
            "initial.angle[0]: -2 is out of range; expected 2 numbers in [-1.5, 1.5]",
        ),
        ({"initial": {"rest": 1}}, "initial.rest: expected true or false, got 1"),
        ({"noise": {"rate": -0.1}}, "noise.rate: -0.1 is out of range; expected a number in [0, inf)"),
        ({"noise": {"rat": 0.1}}, "unknown key noise.'rat' (did you mean 'rate'?)"),
        ({"disturbance": {"K": 0, "J": 0}}, "K and J are both 0"),
        ({"disturbance": {"Q": 1}}, "unknown key disturbance.'Q'"),
        ({"wind": {}}, "unknown section [wind]"),
    ],
)
def test_bad_sets_name_the_field(raw, needle):
    with pytest.raises(ConfigError, match=None) as err:
        set_toml.from_dict(raw)
    assert needle in str(err.value)
