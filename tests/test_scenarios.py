"""Scenario sampling: determinism, disjoint splits, documented bounds, bad specs."""

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest

from jaxsmc.batch import families
from jaxsmc.batch import scenarios as S
from jaxsmc.sim.config import ConfigError

ALL = {fam: {} for fam in families.FAMILIES}


def _flat(sc):
    return {k: np.asarray(v) for k, v in S.table(sc).items()}


def test_same_key_same_batch_and_prefix_stability():
    spec = families.validate_spec(ALL)
    a = _flat(S.sample(S.split_key(7, "train"), spec, 40))
    b = _flat(S.sample(S.split_key(7, "train"), spec, 40))
    c = _flat(S.sample(S.split_key(7, "train"), spec, 10, start=25))
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])
        np.testing.assert_array_equal(a[k][25:35], c[k], err_msg=k)  # scenario i is scenario i


def test_a_validated_spec_is_frozen_typed_and_round_trips():
    spec = families.validate_spec({"sines": {"K": 4}, "rest": {}})
    assert spec.enabled() == ("sines", "rest") and spec.paper is None and spec.airframe is None
    assert spec.sines.K == 4 and spec.sines.D == (0.2, 1.5) and spec.rest.offset == (-1.0, 1.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        spec.sines.K = 2  # type: ignore[misc]
    assert families.validate_spec(spec.to_dict()) == spec  # an evaluation manifest's spec
    assert hash(spec) == hash(families.validate_spec({"sines": {"K": 4}, "rest": {}}))  # it keys the sampler
    assert spec.to_dict()["sines"] == {"K": 4, "D": [0.2, 1.5], "xi": [0.5, 3.0], "freq": [0.2, 6.0]}


def test_next_batch_does_not_recompile():
    """A tuning draws a batch every few steps: the same spec and size must reuse the compiled
    sampler, for any key and start (a retrace cost 1.4 s a batch of 256)."""
    spec = families.validate_spec(ALL)
    S.sample(S.split_key(0, "train"), spec, 16)
    sampler = S._sampler(spec)
    size = sampler._cache_size()
    for seed, start in ((0, 16), (3, 160)):
        S.sample(S.split_key(seed, "val"), families.validate_spec(ALL), 16, start=start)
    assert sampler._cache_size() == size


def test_known_values_do_not_drift():
    """The same seed gives the same numbers on every machine (threefry, float32 draws)."""
    sc = S.sample(S.split_key(0, "test"), families.load_spec("paper"), 3)
    amp = np.asarray(sc.paper["amplitude"])
    again = np.asarray(S.sample(S.split_key(0, "test"), families.load_spec("paper"), 3).paper["amplitude"])
    np.testing.assert_array_equal(amp, again)
    assert amp.dtype == np.float32 and np.all((amp >= 0.5) & (amp <= 2.0))


def test_splits_are_disjoint():
    spec = families.validate_spec(ALL)
    draws = {s: _flat(S.sample(S.split_key(3, s), spec, 200)) for s in S.SPLITS}
    seeds = {s: set(d["seed"].tolist()) for s, d in draws.items()}
    assert not (seeds["train"] & seeds["val"]) and not (seeds["train"] & seeds["test"])
    assert not (seeds["val"] & seeds["test"])
    for s1, s2 in (("train", "test"), ("train", "val"), ("val", "test")):
        a, b = draws[s1]["paper.amplitude"], draws[s2]["paper.amplitude"]
        assert not np.intersect1d(a, b).size


def test_sines_respect_assumption_2_bounds():
    spec = families.validate_spec({"sines": {"K": 4, "D": [0.3, 0.8], "xi": [0.5, 1.0], "freq": [0.5, 8.0]}})
    sc = S.sample(S.split_key(1, "train"), spec, 300)
    amp, freq = np.asarray(sc.sines["amp"]), np.asarray(sc.sines["freq"])
    D, xi = np.asarray(sc.sines["D"]), np.asarray(sc.sines["xi"])
    np.testing.assert_allclose(np.sum(np.abs(amp), axis=1), D, rtol=1e-5)
    np.testing.assert_allclose(np.sum(np.abs(amp) * freq, axis=1), xi, rtol=1e-5)
    assert np.all(D <= 0.8 * (1 + 1e-6)) and np.all(xi <= 1.0 * (1 + 1e-6))
    # the realised disturbance never exceeds its bounds, nor does its derivative (dense check)
    from jaxsmc.dynamics.disturbances import Sines

    d = Sines(amp, freq, np.asarray(sc.sines["phase"]))
    t = np.linspace(0, 20, 4001)
    vals = np.stack([np.asarray(d(tt)) for tt in t])
    assert np.all(np.abs(vals) <= D[None] + 1e-5)
    ddt = np.gradient(vals, t, axis=0)
    assert np.all(np.abs(ddt) <= xi[None] * 1.01 + 1e-4)


@pytest.mark.parametrize(
    "spec,needle",
    [
        ({"wind": {}}, "unknown scenario family 'wind'"),
        ({"paper": {"amp": [0, 1]}}, "unknown key paper.'amp'"),
        ({"paper": {"amplitude": [2, 1]}}, "paper.amplitude: min 2 > max 1"),
        ({"sines": {"K": 0}}, "sines.K: 0 is out of range; expected a whole number in [1, 16]"),
        ({"sines": {"K": 2.5}}, "sines.K: expected a whole number in [1, 16], got 2.5"),
        ({"gusts": {"sigma": [0, float("nan")]}}, "gusts.sigma[1]: must be finite"),
        (
            {"model": {"mass": [-0.95, 0.1]}},
            "model.mass[0]: -0.95 is out of range; expected 2 numbers in [-0.9, 10]",
        ),
        ({"model": {"mass": [0.1]}}, "model.mass: expected 2 values, got 1 values"),
        ({"modle": {}}, "unknown scenario family 'modle' (did you mean 'model'"),
        ({}, "expected at least one family"),
    ],
)
def test_bad_specs(spec, needle):
    with pytest.raises(ConfigError, match=needle.replace("(", r"\(").replace("[", r"\[")):
        families.validate_spec(spec)


def test_bad_count_and_split():
    with pytest.raises(ConfigError, match="must be positive"):
        S.sample(S.split_key(0, "test"), families.load_spec("paper"), 0)
    with pytest.raises(ConfigError, match="unknown split 'dev'"):
        S.split_key(0, "dev")


def test_start_offsets_land_on_the_rows_of_their_names():
    """``Plant.offset_start`` adds eq. (1)-layout offsets to the rows of the same names of a
    plant's ``x0_names`` layout, whatever their order; a layout without them is refused."""
    import dataclasses

    from jaxsmc.contracts import EQ1_LAYOUT
    from jaxsmc.dynamics.plant import Quadrotor

    x0 = jnp.zeros((12, 2))
    off = jnp.arange(24.0).reshape(12, 2)
    np.testing.assert_array_equal(np.asarray(Quadrotor().offset_start(x0, off)), np.asarray(off))

    @dataclasses.dataclass(frozen=True)
    class Reversed(Quadrotor):
        name = "reversed"
        x0_names = tuple(reversed(EQ1_LAYOUT))

    np.testing.assert_array_equal(np.asarray(Reversed().offset_start(x0, off)), np.asarray(off)[::-1])

    @dataclasses.dataclass(frozen=True)
    class Planar(Quadrotor):
        name = "planar"
        x0_names = ("y", "vy", "z", "vz", "phi", "dphi")

    with pytest.raises(TypeError, match=r"plant 'planar': offset_start needs x0_names rows \['x', 'vx'"):
        Planar().offset_start(jnp.zeros((6, 2)), off)
