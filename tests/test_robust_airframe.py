"""jaxsmc attack over the airframe family: the set's [airframe] table (the scenario family's keys,
ranges and defaults), points inside it, the rollout on the perturbed airframe with the nominal
controller, an exported scenario that replays to its cost, bad tables named before any work."""

import jax
import numpy as np
import pytest

import jaxsmc
from jaxsmc.batch import families
from jaxsmc.cli import main
from jaxsmc.robust import export as X
from jaxsmc.robust import set_toml
from jaxsmc.robust import sets as Z
from jaxsmc.sim.config import ConfigError
from jaxsmc.workflows import attack_job as AJ

AIRFRAME = {"tau_up": [0.5, 2.0], "km": [-0.2, 3.0], "delay": [0.0, 0.004]}


def _set(**af):
    raw = {"disturbance": {"K": 1, "J": 0}, "model": {"mass": [0.0, 0.0]}, "airframe": {**AIRFRAME, **af}}
    return set_toml.from_dict(raw)


def test_the_table_takes_the_family_defaults_and_round_trips():
    dset = _set()
    spec = dset.airframe_spec
    assert list(spec) == list(families.FAMILIES["airframe"])  # every key, in the family's order
    assert spec["tau_up"] == [0.5, 2.0] and spec["kf"] == list(families.FAMILIES["airframe"]["kf"].default)
    assert set_toml.from_dict(dset.to_toml()).airframe == dset.airframe
    assert dset.box()[0]["airframe"].shape == (len(spec) + 2 + 5,)  # inertia 3, drag 6
    assert Z.DisturbanceSet().box()[0]["airframe"].shape == (0,)


def test_points_lie_in_the_ranges_and_perturb_the_airframe_the_controller_keeps_the_nominal():
    dset = _set()
    p = Z.sample(dset, jax.random.key(1), 64, np.float64)
    lo, hi = dset.box()
    a = np.asarray(p.airframe)
    assert np.all(a >= lo["airframe"][:, None]) and np.all(a <= hi["airframe"][:, None])
    cfg = jaxsmc.build(jaxsmc.load("crazyflie", overrides=["sim.T=0.2"]), np.float64)
    batch = Z.apply(dset, cfg, p)
    ratio = np.asarray(batch.actuator_params.tau_up).ravel() / float(cfg.actuator_params.tau_up)
    np.testing.assert_allclose(ratio, np.asarray(dset.airframe_draws(a)["tau_up"]), rtol=1e-12)
    assert batch.sim.sensing_delay_max == 0.004 and np.ptp(np.asarray(batch.sensing_delay)) > 0.002
    nominal = np.asarray(batch.nominal_actuator.tau_up).ravel()
    np.testing.assert_array_equal(nominal, float(cfg.actuator_params.tau_up))
    assert not np.any(np.asarray(jaxsmc.simulate(batch, store=False).metrics.diverged))


def test_an_airframe_attack_exports_scenarios_that_replay_to_their_cost(tmp_path):
    bounds = tmp_path / "set.toml"
    bounds.write_text(
        "[disturbance]\nK = 1\nJ = 0\n[model]\nmass = [0.0, 0.0]\ninertia = [0.0, 0.0]\ndrag = [0.0, 0.0]\n"
        "[airframe]\ntau_up = [0.5, 2.0]\ntau_down = [0.5, 2.0]\ndelay = [0.0, 0.004]\n"
    )
    out = tmp_path / "a"
    args = ["attack", "--preset", "crazyflie", "--x64", "--set", "sim.T=0.3", "--bounds", str(bounds)]
    args += ["--method", "gradient,random", "--starts", "4", "--budget", "8", "--keep", "1", "--no-figures"]
    assert main([*args, "--out", str(out)]) == 0
    f = out / "worst" / "gradient_00.toml"
    sc = X.read(f)
    af = sc["set"].airframe_draws(np.asarray(sc["point"].airframe)[:, 0])
    assert 0.5 <= af["tau_up"] <= 2.0 and 0.0 <= af["delay"] <= 0.004
    res = AJ.run_replay_scenario(f, tmp_path / "r", figures=False)
    assert abs(res["value"] - res["reported"]) <= 1e-6 * max(1.0, abs(res["reported"]))


@pytest.mark.parametrize(
    "af, needle",
    [
        (
            {"tau_up": [0.0, 2.0]},
            r"airframe.tau_up\[0\]: 0 is out of range; expected 2 numbers in \[0.05, 20\]",
        ),
        ({"km": [1.0, 0.5]}, "airframe.km: min 1 > max 0.5"),
        (
            {"delay": [0.0, 0.5]},
            r"airframe.delay\[1\]: 0.5 is out of range; expected 2 numbers in \[0, 0.1\]",
        ),
        ({"spin": [0.0, 1.0]}, "unknown key airframe.'spin'"),
    ],
)
def test_bad_airframe_tables_are_named(af, needle):
    with pytest.raises(ConfigError, match=needle):
        _set(**af)


@pytest.mark.parametrize(
    "preset, table, needle",
    [
        ("crazyflie", "t_max = [-0.5, 0.0]\n", "airframe.t_max: the weakest draw"),
        ("paper", "tau_up = [0.5, 2.0]\n", "airframe: perturbs the rotors"),
    ],
)
def test_an_airframe_that_cannot_hover_or_has_no_rotors_is_one_line_exit_2(
    tmp_path, capsys, preset, table, needle
):
    bounds = tmp_path / "set.toml"
    bounds.write_text("[disturbance]\nK = 1\nJ = 0\n[airframe]\n" + table)
    out = tmp_path / "a"
    args = ["attack", "--preset", preset, "--bounds", str(bounds), "--starts", "2", "--budget", "2"]
    assert main([*args, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1
    assert not (out / "worst").exists()


def test_rest_starts_are_offsets_from_the_reference_start_scaled_like_the_family():
    dset = set_toml.from_dict(
        {"disturbance": {"K": 1, "J": 0}, "initial": {"rest": True, "position": [-1.0, 1.0]}}
    )
    assert set_toml.from_dict(dset.to_toml()).rest
    cfg = jaxsmc.build(jaxsmc.load("crazyflie"), np.float64)
    p = Z.sample(dset, jax.random.key(2), 8, np.float64)
    x0 = np.asarray(Z.apply(dset, cfg, p).x0)
    start = np.asarray(jaxsmc.control.references.at(cfg.reference, np.float64(0.0))[0])[:3]
    length = float(cfg.scale.length)
    off = np.asarray(p.offset)
    np.testing.assert_allclose(x0[[0, 2, 4]], start[:, None] + length * off[[0, 2, 4]], atol=1e-12)
    np.testing.assert_array_equal(x0[[1, 3, 5, 6, 7, 8, 9, 11]], 0.0)
    with pytest.raises(ConfigError, match="initial.rest: expected true or false"):
        set_toml.from_dict({"initial": {"rest": 1}})
