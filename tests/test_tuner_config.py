"""The tuning config: defaults, validation errors that name the field, the base simulator config."""

import dataclasses
import tomllib
from pathlib import Path

import pytest

from jaxsmc.sim.config import ConfigError
from jaxsmc.tuner import config as TC


def test_bad_tuning_config():
    with pytest.raises(ConfigError, match=r"optim.lr: 0 is out of range; expected a number in \(0, inf\)"):
        TC.validate({"optim": {"lr": 0.0}})
    with pytest.raises(ConfigError, match="unknown key optim.'learning_rate'"):
        TC.validate({"optim": {"learning_rate": 0.1}})
    with pytest.raises(ConfigError, match=r"unknown key cost.'w_chater' \(did you mean 'w_chatter'\?\)"):
        TC.validate({"cost": {"w_chater": 0.1}})
    with pytest.raises(ConfigError, match=r"unknown section \[optm\] \(did you mean 'optim'\?\)"):
        TC.validate({"optm": {"steps": 1}})
    with pytest.raises(ConfigError, match=r"robust.mode: expected one of none, cvar, minmax, got 'max'"):
        TC.validate({"robust": {"mode": "max"}})
    with pytest.raises(ConfigError, match=r"base.set: expected a list, got 'plant.m=1'"):
        TC.validate({"base": {"set": "plant.m=1"}})
    with pytest.raises(ConfigError, match="optim.horizons: steps must start at 0"):
        TC.validate({"optim": {"horizons": [[3, 1.0]]}})
    with pytest.raises(ConfigError, match="cost.chatter_from: 2 s must be below every training horizon"):
        TC.validate({"cost": {"chatter_from": 2.0}, "optim": {"horizons": [[0, 2.0]]}})
    with pytest.raises(ConfigError, match="cost.dual_rate: needs cost.chatter_cap > 0"):
        TC.validate({"cost": {"dual_rate": 1.0}})
    with pytest.raises(
        ConfigError, match=r"cost.chatter_cap: -1 is out of range; expected a number in \[0, inf\)"
    ):
        TC.validate({"cost": {"chatter_cap": -1.0}})
    with pytest.raises(ConfigError, match="cost.term_cap: 0 .off. or at least 1"):
        TC.validate({"cost": {"term_cap": 0.5}})


def test_tuning_folder_default_is_the_packaged_default():
    here = Path(__file__).parents[1] / "tuning" / "default.toml"
    assert TC.validate(tomllib.loads(here.read_text())) == TC.default_config()


def test_a_validated_config_is_frozen_typed_and_changed_by_updated():
    tc = TC.default_config()
    assert isinstance(tc.optim, TC.Optim) and isinstance(tc.optim.steps, int)
    assert tc.optim.horizons == ((0, 2.0), (40, 4.0)) and isinstance(tc.tune.params, tuple)
    with pytest.raises(dataclasses.FrozenInstanceError):
        tc.optim.steps = 3  # type: ignore[misc]
    small = TC.updated(tc, optim={"steps": 3}, scenarios={"batch": 4})
    assert (small.optim.steps, small.scenarios.batch, tc.optim.steps) == (3, 4, 100)
    assert small.cost == tc.cost  # the other sections as they were
    with pytest.raises(
        ConfigError, match=r"optim.steps: 0 is out of range; expected a whole number in \[1, inf\)"
    ):
        TC.updated(tc, optim={"steps": 0})
    with pytest.raises(ConfigError, match=r"unknown key optim.'stepz' \(did you mean 'steps'\?\)"):
        TC.updated(tc, optim={"stepz": 3})
    with pytest.raises(ConfigError, match=r"unknown section \[optm\] \(did you mean 'optim'\?\)"):
        TC.updated(tc, optm={"steps": 3})


def test_validate_fills_every_default_and_base_raw_applies_the_horizon():
    tc = TC.validate({"base": {"set": ["sim.dt=0.002"]}})
    assert tc.to_dict().keys() == TC.SCHEMA.keys()
    assert all(tc.to_dict()[s].keys() == TC.SCHEMA[s].keys() for s in TC.SCHEMA)
    assert TC.validate(tc.to_dict()) == tc  # what config.toml holds gives the config back
    raw = TC.base_raw(tc, 1.0)
    assert raw["sim"]["T"] == 1.0 and raw["sim"]["dt"] == 0.002
    assert raw["metrics"]["tv_from"] == 0.0
    assert TC.base_raw(tc, 2.0, train=True)["metrics"]["tv_from"] == tc.cost.chatter_from == 1.0


def test_the_tuned_gains_come_from_the_base_controllers_table():
    pid = {"base": {"preset": "pid", "surface": ""}}
    tc = TC.validate({**pid, "tune": {"params": ["kp", "kd"]}})
    assert [p.name for p in TC.tuned_params(tc)] == ["kp", "kd"] and TC.controller_name(tc) == "pid"
    assert TC.base_raw(tc)["controller"]["kind"] == "pid"
    with pytest.raises(ConfigError, match="'lam1' is not a tunable gain"):
        TC.validate({**pid, "tune": {"params": ["lam1"]}})
    assert TC.controller_name(TC.default_config()) == "itsmc"


def test_the_long_horizon_check_needs_two_windows_and_whole_starts():
    with pytest.raises(ConfigError, match=r"eval.long_T: 0 \(no long-horizon check\) or at least 20 s"):
        TC.validate({"eval": {"long_T": 15.0}})
    with pytest.raises(
        ConfigError, match=r"eval.long_starts: expected a whole number in \[1, inf\), got 1.5"
    ):
        TC.validate({"eval": {"long_T": 60.0, "long_starts": 1.5}})
    assert TC.validate({"eval": {"long_T": 60.0}}).eval.long_starts == 8


def test_tune_checks_every_candidate_over_the_long_horizon():
    import jax
    from tiny_tuning import tiny

    from jaxsmc.tuner.run import Run
    from jaxsmc.workflows import tune_job

    lines = []
    run = Run(tiny(eval={"long_T": 20.0, "long_starts": 1}), jax.devices()[:1], log=lines.append)
    out = tune_job._long_horizon(run, {"paper": run.u0, "tuned": run.u0}, "tuned", lines.append)
    assert set(out) == {"paper", "tuned"} and out["paper"]["T"] == 20.0
    assert out["paper"]["chatter_first"] == out["tuned"]["chatter_first"]  # the same gains
    assert any(s.startswith("long-horizon check of the tuned gains") for s in lines)
    assert sum("long horizon 20 s, 1 rest starts" in s for s in lines) == 2
    assert tune_job._long_horizon(Run(tiny(), jax.devices()[:1]), {"a": run.u0}, "a", print) == {}


def _tune_args(*argv):
    from jaxsmc.cli.parser import build_parser

    args = build_parser().parse_args(["tune", *argv])
    args.preset_given = args.preset is not None  # as jaxsmc.cli.main does
    return args


def test_tune_set_routes_tuning_keys_to_the_tuning_config_and_the_rest_to_the_simulator():
    from jaxsmc.cli.commands import tune_config

    tc = tune_config(_tune_args("--set", "optim.steps=7", "plant.m=0.9", "scenarios.family=rest"))
    assert tc.optim.steps == 7 and tc.scenarios.family == "rest"
    assert tc.base.set[-1] == "plant.m=0.9"
    with pytest.raises(
        ConfigError, match=r"unknown key optim.'stepz' \(did you mean 'steps'\?\); known keys: steps"
    ):
        tune_config(_tune_args("--set", "optim.stepz=7"))
    with pytest.raises(ConfigError, match=r"optim.steps: expected a whole number in \[1, inf\), got 1.5"):
        tune_config(_tune_args("--set", "optim.steps=1.5"))


def test_quick_shrinks_the_run_and_set_applies_after_it():
    from jaxsmc.cli.commands import tune_config

    tc = tune_config(_tune_args("--config", "tuning/crazyflie.toml", "--quick", "--set", "scenarios.test=8"))
    assert tc.optim.steps == 6 and tc.optim.horizons == ((0, 2.0),)
    assert tc.scenarios.batch == 8 and tc.scenarios.test == 8
    assert tc.baseline.method == "none" and tc.eval.long_T == 0.0
    assert tc.scenarios.family == "tuning/scenarios/crazyflie-airframe.toml"  # the rest is kept


def test_a_run_that_keeps_its_start_writes_the_start_gains_exactly():
    import jax
    import numpy as np
    from tiny_tuning import tiny

    import jaxsmc
    from jaxsmc.tuner.report import gains_toml
    from jaxsmc.tuner.run import Run

    run = Run(tiny(), jax.devices()[:1], log=lambda s: None)
    start = jaxsmc.load("paper")["gains"]
    exact = tomllib.loads(gains_toml(run, None, "start"))["gains"]
    trip = tomllib.loads(gains_toml(run, run.u0, "start"))["gains"]
    for k in run.params:
        np.testing.assert_array_equal(np.float32(exact[k.name]), np.float32(start[k.name]), err_msg=k.name)
        np.testing.assert_allclose(trip[k.name], start[k.name], rtol=1e-5)  # the parametrisation's ulps


def test_a_horizon_replaces_fields_of_the_built_config_and_reads_no_file(monkeypatch):
    """``Run.cfg(T, train)`` is what building the base config at ``sim.T = T`` (and, for the
    training cost, ``metrics.tv_from = cost.chatter_from``) gives, without reading the preset
    again."""
    import jax
    import numpy as np
    from tiny_tuning import tiny

    from jaxsmc.sim.built import build
    from jaxsmc.tuner import run as RM

    tc = tiny(cost={"chatter_from": 0.1})
    run = RM.Run(tc, devices=jax.devices()[:1])
    monkeypatch.setattr(RM, "base_raw", lambda *a, **k: pytest.fail("the preset was read again"))
    for T, train in ((0.3, True), (0.5, False), (2.0, True), (2.0, False)):
        got, want = run.cfg(T, train), build(TC.base_raw(tc, T, train))
        assert jax.tree.structure(got) == jax.tree.structure(want)
        for a, b in zip(jax.tree.leaves(got), jax.tree.leaves(want)):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
            assert np.asarray(a).dtype == np.asarray(b).dtype
    with pytest.raises(TC.ConfigError, match="metrics.tv_from: must be below the horizon sim.T = 0.05 s"):
        run.cfg(0.05, True)
