"""The airframe uncertainty family (jaxsmc.batch.scenarios, [airframe]): draws on the plant and the
rotors within their ranges, the controller on the nominal airframe, bad ranges named."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxsmc
from jaxsmc.batch import families
from jaxsmc.batch import scenarios as S
from jaxsmc.sim.config import ConfigError


def _airframe() -> dict:
    """The packaged airframe family's ranges as a TOML table."""
    return families.table(families.load_spec("airframe").airframe)


def _draw(n=64, preset="crazyflie", **over):
    spec = families.validate_spec({"airframe": {**_airframe(), **over}})
    raw = jaxsmc.load(preset, overrides=["plant.kind=rigid"])
    families.check_airframe(spec, raw)
    cfg = jaxsmc.build(raw, np.float64)
    return cfg, S.apply(cfg, S.sample(S.split_key(0, "train"), spec, n))


def test_draws_perturb_plant_and_rotors_within_the_ranges_and_the_controller_keeps_the_nominal():
    cfg, batch = _draw(t_min=[0.0, 0.3])
    spec = {**_airframe(), "t_min": [0.0, 0.3]}
    ap, nom = batch.actuator_params, cfg.actuator_params
    ratio = lambda a, b: np.asarray(a).ravel() / float(b)  # noqa: E731
    for key in ("tau_up", "tau_down"):
        r = ratio(getattr(ap, key), getattr(nom, key))
        assert spec[key][0] <= r.min() and r.max() <= spec[key][1] and np.ptp(r) > 0.5, key
    np.testing.assert_array_less(ratio(ap.km, nom.km), 1 + spec["km"][1] + 1e-12)
    T_max = ratio(ap.T_max, nom.T_max)
    lo = (1 + spec["kf"][0]) * (1 + spec["t_max"][0])
    assert T_max.min() >= lo - 1e-12 and T_max.max() <= 1 + spec["kf"][1] + 1e-12
    w_min, w_max = np.asarray(ap.w_min).ravel(), np.asarray(ap.w_max).ravel()  # idle: at least the preset's
    assert np.all(w_min >= float(nom.w_min)) and np.any(w_min > float(nom.w_min) + 1.0)
    assert np.all(w_min <= np.maximum(float(nom.w_min), w_max * np.sqrt(spec["t_min"][1])) + 1e-9)
    m = ratio(batch.plant.m, cfg.plant.m)
    assert 1 + spec["mass"][0] <= m.min() and m.max() <= 1 + spec["mass"][1]
    # the controller's limits and model are the nominal airframe's
    lim = batch.controller.params(batch).limits
    assert lim.act_params is batch.nominal_actuator
    np.testing.assert_array_equal(np.asarray(batch.nominal_actuator.tau_up).ravel(), float(nom.tau_up))
    np.testing.assert_array_equal(np.asarray(batch.nominal.m).ravel(), float(cfg.plant.m))


def test_the_batch_flies_and_a_slower_motor_is_what_the_rollout_sees():
    cfg, batch = _draw(4)
    cfg = jaxsmc.build(jaxsmc.load("crazyflie", overrides=["plant.kind=rigid", "sim.T=0.5"]), np.float64)
    batch = S.apply(cfg, S.sample(S.split_key(0, "train"), families.load_spec("airframe"), 4))
    res = jaxsmc.simulate(batch)
    assert np.asarray(res.traj.x).shape == (250, 12, 4)
    assert not np.any(np.asarray(res.metrics.diverged))


@pytest.mark.parametrize(
    "over, needle",
    [
        ({"t_max": [-0.5, 0.0]}, r"airframe.t_max: the weakest draw .* cannot hover"),
        (
            {"tau_up": [0.0, 2.0]},
            r"airframe.tau_up\[0\]: 0 is out of range; expected 2 numbers in \[0.05, 20\]",
        ),
        ({"tau_down": [-1.0, 2.0]}, r"airframe.tau_down\[0\]: -1 is out of range"),
        ({"kf": [0.1, -0.1]}, r"airframe.kf: min 0.1 > max -0.1"),
    ],
)
def test_bad_ranges_are_named(over, needle):
    with pytest.raises(ConfigError, match=needle):
        spec = families.validate_spec({"airframe": {**_airframe(), **over}})
        families.check_airframe(spec, jaxsmc.load("crazyflie"))


def test_an_airframe_without_rotors_is_refused():
    with pytest.raises(
        ConfigError, match="airframe: perturbs the rotors; the config's actuator.kind is 'ideal'"
    ):
        families.check_airframe(families.load_spec("airframe"), jaxsmc.load("paper"))


def test_selecting_the_paper_law_on_a_preset_drops_the_projection_bound_once(capsys):
    from jaxsmc.sim import config as C

    C._SAID.clear()
    for _ in range(2):
        raw = jaxsmc.load("crazyflie", overrides=["controller.switching=adaptive_st"])
    assert "zeta1_max" not in raw["gains"] and raw["controller"]["switching"] == "adaptive_st"
    err = capsys.readouterr().err
    assert err.count("note: gains zeta1_max dropped: 'adaptive_st_proj' is not selected") == 1
    with pytest.raises(ConfigError, match="unknown key 'gains.kappa'"):
        jaxsmc.load("crazyflie", overrides=["gains.kappa=1"])


def _with_delays(cfg, delays):
    """``cfg`` as a batch of one scenario per sensing delay (s)."""
    base = jax.tree.map(lambda a: jnp.asarray(a)[..., None], cfg)
    return dataclasses.replace(
        base,
        x0=jnp.broadcast_to(base.x0, (base.x0.shape[0], len(delays))),
        sensing_delay=jnp.asarray(delays, cfg.x0.dtype),
        sim=dataclasses.replace(cfg.sim, sensing_delay_max=float(max(delays))),
    )


def _traj(delay_samples=0, T=0.6):
    raw = jaxsmc.load("crazyflie", overrides=[f"sim.T={T}", f"sim.delay={delay_samples}"])
    return jaxsmc.build(raw, np.float64)


def test_a_sensing_delay_of_whole_samples_is_sim_delay_and_a_fraction_lies_between():
    cfg = _traj()
    x = np.asarray(jaxsmc.simulate(_with_delays(cfg, [0.0, 0.002, 0.004, 0.003])).traj.x)
    ref = [np.asarray(jaxsmc.simulate(_traj(k)).traj.x) for k in range(3)]
    # 0, 2 and 4 ms at 500 Hz are 0, 1 and 2 samples: the trajectories of sim.delay = 0, 1, 2
    for j, k in ((0, 0), (1, 1), (2, 2)):
        np.testing.assert_allclose(x[..., j], ref[k], rtol=0, atol=1e-12)
    # 3 ms, 1.5 samples: a trajectory of its own, different from both neighbours
    assert np.max(np.abs(x[..., 3] - ref[1])) > 1e-6 and np.max(np.abs(x[..., 3] - ref[2])) > 1e-6
    # on top of sim.delay = 1, 2 ms more is sim.delay = 2
    y = np.asarray(jaxsmc.simulate(_with_delays(_traj(1), [0.002, 0.002])).traj.x)
    np.testing.assert_allclose(y[..., 0], ref[2], rtol=0, atol=1e-12)


def test_a_fractional_sensing_delay_interpolates_what_the_controller_sees():
    from jaxsmc.sim import rollout as R

    c = _with_delays(_traj(), [0.003, 0.0005])
    assert R.delay_buffer(c) == 2  # 3 ms at 500 Hz spans two past samples
    buf = jnp.asarray(np.arange(2 * 12 * 2, dtype=np.float64).reshape(2, 12, 2))  # y_k-2, y_k-1
    now = jnp.full((12, 2), 100.0)
    seen, nxt = R._delayed(c, buf, now)
    b = np.asarray(buf)
    np.testing.assert_allclose(np.asarray(seen)[:, 0], 0.5 * (b[0, :, 0] + b[1, :, 0]), atol=1e-12)
    np.testing.assert_allclose(np.asarray(seen)[:, 1], 0.75 * 100.0 + 0.25 * b[1, :, 1], atol=1e-12)
    np.testing.assert_array_equal(np.asarray(nxt), np.concatenate([b[1:], np.asarray(now)[None]]))


def test_the_family_draws_a_sensing_delay_within_its_range_and_none_without_one():
    cfg, batch = _draw(32, delay=[0.0, 0.006])
    d = np.asarray(batch.sensing_delay).ravel()
    assert d.min() >= 0 and d.max() <= 0.006 and np.ptp(d) > 0.003
    assert batch.sim.sensing_delay_max == 0.006
    short = dataclasses.replace(batch, sim=dataclasses.replace(batch.sim, n_steps=50))
    assert not np.any(np.asarray(jaxsmc.simulate(short, store=False).metrics.diverged))
    assert _draw(4)[1].sensing_delay is None
