"""The TOML loader validates every field and names the offending one."""

import math

import numpy as np
import pytest

import jaxsmc
from jaxsmc.sim.config import ConfigError, load, validate
from jaxsmc.sim.files import read_preset
from jaxsmc.sim.gains_file import apply_gains_file


def _bad(match, preset="paper", **kw):
    with pytest.raises(ConfigError, match=match):
        load(preset, **kw)


def test_paper_preset_holds_every_spec_value():
    raw = load("paper")
    assert raw["plant"] == {
        "kind": "quadrotor",
        "g": 9.8,
        "m": 2.5,
        "Jx": 0.018,
        "Jy": 0.018,
        "Jz": 0.025,
        "Jr": 0.06,
        "K": [0.015] * 6,
        "Omega_r": 0.0,
    }
    assert raw["sim"]["x0"] == [1, -1, 1, 0, 0, 0, 1, -1, 1, 0, 0, 0]
    g = raw["gains"]
    assert g["lam1"] == [90, 80, 70, 80, 80, 90] and g["lam2"] == [20, 20, 20, 30, 30, 10]
    assert g["gam1"] == [0.95, 0.95, 0.92, 0.95, 0.95, 0.95] and g["eps"] == [12, 10, 12, 10, 10, 10]
    assert g["mu"] == [0.04] * 3 + [0.05] * 3 and g["tau"] == [1, 1, 1, 0.8, 0.8, 0.8]
    assert g["zetam"] == g["eta"] == [1.8] * 3 + [0.2] * 3 and g["zeta1_0"] == [0.015] * 6
    assert g["beta"] == [2, 10, 5, 10, 10, 5] and g["lam_t"] == [0.5] + [0.9] * 5
    assert raw["controller"]["wn"] == 200 and raw["sim"]["dt"] == 0.001 and raw["sim"]["T"] == 20


def test_rejects_negative_gain():
    _bad(r"gains\.lam1\[2\].*out of range", overrides=["gains.lam1=[90,80,-70,80,80,90]"])


def test_rejects_wrong_length_vector():
    _bad(r"gains\.eps: expected 6 values, got 3", overrides=["gains.eps=[1,2,3]"])


def test_rejects_unknown_key_in_file(tmp_path):
    raw = read_preset("paper")
    raw["gains"]["lambda9"] = [1.0] * 6
    with pytest.raises(ConfigError, match=r"unknown key gains\.'lambda9'"):
        validate(raw)
    _bad(r"unknown key 'gains.lambda9'", overrides=["gains.lambda9=1"])
    _bad(r"unknown section 'gainz'", file=_write(tmp_path, raw | {"gainz": {}}))


def _write(tmp_path, raw):
    from jaxsmc.io import toml_dumps

    p = tmp_path / "c.toml"
    p.write_text(toml_dumps(raw))
    return p


def test_rejects_nan_bad_dt_and_ranges():
    _bad(r"plant\.m: must be finite", overrides=["plant.m=nan"])
    _bad(r"sim\.dt: .*out of range", overrides=["sim.dt=0"])
    _bad(r"sim\.T: .*out of range", overrides=["sim.T=-1"])
    _bad(r"sim\.T: 1\.0005 s is not a whole multiple of sim\.dt", overrides=["sim.T=1.0005"])
    _bad(r"gains\.gam1\[0\]: 1 is out of range", overrides=["gains.gam1=[1,0.9,0.9,0.9,0.9,0.9]"])
    _bad(r"controller\.surface: expected one of", overrides=["controller.surface=fancy"])
    _bad(r"unknown preset 'nope'", preset="nope")
    _bad(r"sim\.integrator", overrides=["sim.integrator=rk45"])


def test_scalar_sets_every_channel_and_reference_kind_resets():
    raw = load("paper", overrides=["gains.lam1=7", "reference.kind=figure8", "reference.omega=0.3"])
    assert raw["gains"]["lam1"] == [7.0] * 6
    assert raw["reference"] == {"kind": "figure8", "amplitude": 1.0, "omega": 0.3, "height": 1.0, "psi": 0.0}
    _bad(r"unknown key 'reference.radius'", overrides=["reference.kind=hover", "reference.radius=1"])


def test_gains_file_round_trip(tmp_path):
    p = tmp_path / "gains.toml"
    p.write_text("[gains]\nlam1 = [1, 2, 3, 4, 5, 6]\n[meta]\nnote = 'x'\n")
    raw = apply_gains_file(load("paper"), p)
    assert validate(raw)["gains"]["lam1"] == [1, 2, 3, 4, 5, 6]
    p.write_text("[gains]\nlam9 = 1\n")
    with pytest.raises(ConfigError, match="unknown key gains.'lam9'"):
        apply_gains_file(load("paper"), p)


def test_build_dtype():
    cfg = jaxsmc.build(load("paper"), np.float32)
    assert cfg.x0.dtype == np.float32 and cfg.sim.n_steps == 20000 and math.isclose(cfg.sim.T, 20.0)


def test_a_gains_file_knows_its_controller_and_airframe(tmp_path, capsys):
    from jaxsmc.sim.gains_file import airframe_hash

    raw = jaxsmc.load("crazyflie")
    h = airframe_hash(raw)
    g = tmp_path / "g.toml"
    g.write_text(
        f'[gains]\nlam1 = 5.0\n[meta]\ncontroller = "smc"\nairframe = "crazyflie"\nairframe_hash = "{h}"\n'
    )
    assert jaxsmc.load("crazyflie", gains_file=g)["gains"]["lam1"] == [5.0] * 6
    assert "warning" not in capsys.readouterr().err
    jaxsmc.load("crazyflie", gains_file=g, overrides=["plant.m=0.031"])  # another airframe: a warning
    assert f"warning: gains file {str(g)!r}: tuned on airframe 'crazyflie' ({h})" in capsys.readouterr().err
    with pytest.raises(jaxsmc.ConfigError, match="the config's \\[plant\\] and \\[actuator\\] differ"):
        jaxsmc.load("crazyflie", gains_file=g, overrides=["plant.m=0.031"], strict=True)
    p = tmp_path / "pid.toml"
    p.write_text('[gains]\nkp = 1.0\n[meta]\ncontroller = "pid"\n')
    with pytest.raises(
        jaxsmc.ConfigError, match="tuned for controller 'pid', the config's controller.kind is 'smc'"
    ):
        jaxsmc.load("crazyflie", gains_file=p, overrides=["controller.kind=pid"] * 0)
    assert (
        jaxsmc.load("crazyflie", gains_file=p, overrides=["controller.kind=pid"])["gains"]["kp"] == [1.0] * 6
    )


def test_the_termination_bounds_have_a_section_of_their_own():
    """``[termination]``: optional (defaults 1e4 and no tilt check), and the keys' old place in
    ``[sim]`` is an error that names where they went."""
    raw = jaxsmc.load("paper")
    assert raw["termination"] == {"divergence_bound": 1.0e4, "tilt_bound": 0.0}
    assert jaxsmc.load("crazyflie")["termination"]["tilt_bound"] == 90.0
    bare = {k: v for k, v in raw.items() if k != "termination"}
    assert validate(bare)["termination"] == raw["termination"]
    with pytest.raises(ConfigError, match=r"^sim.tilt_bound: moved to termination.tilt_bound$"):
        validate({**raw, "sim": {**raw["sim"], "tilt_bound": 90.0}})
