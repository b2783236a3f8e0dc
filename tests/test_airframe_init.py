"""A new airframe as a short file (jaxsmc.airframe): start gains scaled by the bandwidth ratio
(identity at the base's motors), the drone-models conversion against that package's own curves,
jaxsmc airframe init writing a file that loads and flies, and refusing what cannot be written."""

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

import jaxsmc
from jaxsmc.airframe import drone_models as DM
from jaxsmc.airframe import start_gains, write_airframe
from jaxsmc.cli import main
from jaxsmc.sim.config import ConfigError

DATA = Path(__file__).parent / "data" / "drone_models_cf2x_L250.toml"
SMALL = ["plant.m=0.25", "actuator.kf=2e-7", "actuator.w_max=2200", "actuator.tau_up=0.05"]


def test_start_gains_scale_frequencies_by_the_ratio_of_time_constants():
    g = jaxsmc.load("crazyflie")["gains"]
    assert start_gains(g, 0.072, 0.072) == {
        k: [float(f"{v:.4g}") for v in g[k]] if k in ("lam1", "lam2", "eps", "zetam", "eta") else g[k]
        for k in g
    }
    half = start_gains(g, 0.072, 0.144)  # motors twice as slow: every frequency halved
    np.testing.assert_allclose(half["lam1"], np.asarray(g["lam1"]) / 4, rtol=1e-3)
    np.testing.assert_allclose(half["lam2"], np.asarray(g["lam2"]) / 2, rtol=1e-3)
    assert half["mu"] == g["mu"] and half["gam1"] == g["gam1"] and half["zeta1_max"] == g["zeta1_max"]


def test_the_drone_models_conversion_keeps_its_thrust_limits_and_curves():
    p = DM.load_drone_models("cf2x_L250", DATA)
    plant, act, info = DM.from_drone_models(p)
    # thrust limits exact, the thrust curve within the reported fit error over the range
    assert act["kf"] * act["w_max"] ** 2 == pytest.approx(p["thrust_max"], rel=1e-12)
    assert act["kf"] * act["w_min"] ** 2 == pytest.approx(p["thrust_min"], rel=1e-12)
    rpm = np.linspace(*info["rpm"], 50)
    T = sum(c * rpm**i for i, c in enumerate(p["rpm2thrust"]))
    w = rpm * 2 * math.pi / 60
    assert np.max(np.abs(act["kf"] * w**2 / T - 1)) <= info["kf_fit_error"] + 1e-12
    assert info["kf_fit_error"] < 0.11  # the set's curve is not a pure square: about 10 %
    # torque/thrust ratio, arm, motor response, mass, inertia as the set gives them
    assert act["km"] / act["kf"] == pytest.approx(p["thrust2torque"], rel=1e-12)
    assert act["arm"] == pytest.approx(math.sqrt(2) * p["L"], rel=1e-12)
    assert act["tau_up"] == act["tau_down"] == pytest.approx(1 / p["rotor_dyn_coef_simple"], rel=1e-12)
    assert plant["m"] == p["mass"] and plant["Jx"] == p["J"][0][0] and plant["Jz"] == p["J"][2][2]
    with pytest.raises(ConfigError, match="no parameter set 'cf9'"):
        DM.load_drone_models("cf9", DATA)


def test_init_writes_a_commented_file_that_extends_its_base_and_flies(tmp_path, capsys):
    f = tmp_path / "my250.toml"
    assert main(["airframe", "init", str(f), "--from", "crazyflie", "--set", *SMALL]) == 0
    assert "250 g, thrust-to-weight 1.58" in capsys.readouterr().out
    text = f.read_text()
    assert text.count('extends = "crazyflie"') == 1 and "# kg, take-off mass" in text
    t = tomllib.loads(text)
    base = jaxsmc.load("crazyflie")
    np.testing.assert_allclose(
        t["gains"]["lam1"], np.asarray(base["gains"]["lam1"]) * (0.072 / 0.05) ** 2, rtol=1e-3
    )
    raw = jaxsmc.load(str(f), overrides=["sim.T=2"])
    assert raw["plant"]["m"] == 0.25 and raw["sim"]["dt"] == base["sim"]["dt"]  # the rest from the base
    assert not bool(jaxsmc.simulate(jaxsmc.build(raw), store=False).metrics.diverged)
    # its PID beside it: the base's settings, gains scaled (kp, kv by r, ki by r^2)
    pid = jaxsmc.load(str(f), overrides=["controller.kind=pid"])
    cf = jaxsmc.load("crazyflie", overrides=["controller.kind=pid"])
    r = 0.072 / 0.05
    assert pid["controller"]["limits"] is True and (tmp_path / "my250-pid.toml").exists()
    np.testing.assert_allclose(pid["gains"]["kv"], np.asarray(cf["gains"]["kv"]) * r, rtol=1e-3)
    np.testing.assert_allclose(pid["gains"]["ki"], np.asarray(cf["gains"]["ki"]) * r**2, rtol=1e-3)
    np.testing.assert_allclose(pid["gains"]["kd"], cf["gains"]["kd"], rtol=1e-3)


def test_init_from_drone_models_and_a_file_base(tmp_path, monkeypatch):
    monkeypatch.setattr(DM, "_params_file", lambda: DATA)
    f = tmp_path / "cf.toml"
    res = write_airframe(f, "drone-models:cf2x_L250")
    assert "drone-models' cf2x_L250" in f.read_text() and res["raw"]["plant"]["m"] == 0.0319
    g = tmp_path / "sub" / "heavier.toml"
    g.parent.mkdir()
    write_airframe(g, str(f), overrides=["plant.m=0.035"])
    assert 'extends = "../cf.toml"' in g.read_text()
    assert jaxsmc.load(str(g))["actuator"]["kf"] == res["raw"]["actuator"]["kf"]


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--set", "actuator.w_max=1000"], "cannot hover"),
        (["--from", "nosuch"], "nosuch"),
        (["--from", "drone-models:cf2x_L250", "--set", "plant.mass=1"], "plant"),
        (["--set", "plant.m"], "plant.m"),
    ],
)
def test_bad_input_is_one_line_exit_2_and_nothing_is_written(tmp_path, capsys, monkeypatch, argv, needle):
    monkeypatch.setattr(DM, "_params_file", lambda: DATA)
    f = tmp_path / "bad.toml"
    assert main(["airframe", "init", str(f), *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1, err
    assert list(tmp_path.iterdir()) == []


def test_an_existing_file_is_not_overwritten(tmp_path, capsys):
    f = tmp_path / "mine.toml"
    f.write_text("# mine\n")
    assert main(["airframe", "init", str(f)]) == 2
    assert "exists" in capsys.readouterr().err and f.read_text() == "# mine\n"
