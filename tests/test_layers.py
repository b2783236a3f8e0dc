"""Configs that extend a base (jaxsmc.sim.layers): merging, sources, bad bases."""

import pytest

import jaxsmc
from jaxsmc.cli import main
from jaxsmc.sim import layers
from jaxsmc.sim.config import ConfigError


def _write(path, text):
    path.write_text(text)
    return path


def test_a_short_file_takes_everything_else_from_its_base_and_says_where(tmp_path):
    text = 'extends = "crazyflie"\n[plant]\nm = 0.25\n[actuator]\nkf = 1.2e-7\nw_max = 3000.0\n'
    f = _write(tmp_path / "mine.toml", text)
    raw = jaxsmc.load(file=f)
    base = jaxsmc.load("crazyflie")
    assert raw["plant"]["m"] == 0.25 and raw["actuator"]["kf"] == 1.2e-7
    assert {k: v for k, v in raw["plant"].items() if k != "m"} == {
        k: v for k, v in base["plant"].items() if k != "m"
    }
    assert raw["gains"] == base["gains"] and raw["sim"] == base["sim"]
    _, src = layers.resolve(str(f))
    assert src[("plant", "m")] == str(f) and src[("plant", "Jx")] == "preset crazyflie"
    # a file extending that file, by a path relative to it; --preset takes a file too
    (tmp_path / "sub").mkdir()
    g = _write(tmp_path / "sub" / "heavier.toml", 'extends = "../mine.toml"\n[plant]\nm = 0.3\n')
    raw2 = jaxsmc.load(str(g))
    assert raw2["plant"]["m"] == 0.3 and raw2["actuator"]["kf"] == 1.2e-7


def test_a_new_kind_starts_its_section_afresh(tmp_path):
    f = _write(tmp_path / "eq1.toml", 'extends = "crazyflie"\n[plant]\nkind = "quadrotor"\n')
    with pytest.raises(ConfigError, match=r"plant.g: missing"):
        jaxsmc.load(file=f)  # eq. (1)'s keys are not the rigid body's: nothing carried over
    g = _write(tmp_path / "pid.toml", 'extends = "crazyflie"\n[controller]\nkind = "pid"\nlimits = true\n')
    raw = jaxsmc.load(file=g)
    assert raw["controller"]["kind"] == "pid" and "kp" in raw["gains"] and "lam1" not in raw["gains"]


@pytest.mark.parametrize(
    "text, needle",
    [
        ('extends = "nonesuch"\n', r"extends 'nonesuch': unknown preset 'nonesuch'"),
        ('extends = "missing.toml"\n', r"extends 'missing.toml': config file .*missing.toml' does not exist"),
        ('extends = "a.toml"\n', r"extends forms a cycle"),
        ("extends = 3\n", r"extends must name a preset or a file, got 3"),
        ('extends = "crazyflie"\n[plant]\nmass = 1.0\n', r"unknown key plant.'mass'"),
    ],
)
def test_bad_bases_are_one_line_errors(tmp_path, text, needle):
    f = _write(tmp_path / "a.toml", text)
    with pytest.raises(ConfigError, match=needle):
        jaxsmc.load(file=f)


def test_show_config_prints_the_resolved_config_with_sources_and_exits_2_on_a_bad_key(tmp_path, capsys):
    f = _write(tmp_path / "mine.toml", 'extends = "crazyflie"\n[plant]\nm = 0.025\n')
    assert main(["show-config", "--config", str(f), "--set", "sim.T=2"]) == 0
    out = capsys.readouterr().out
    assert f"m = 0.025  # {f}" in out and "T = 2.0  # --set" in out and "g = 9.8  # preset crazyflie" in out
    assert "Omega_r = 0.0  # default" in out
    assert main(["show-config", "--config", str(f), "--set", "plant.mass=1"]) == 2
    assert "unknown key 'plant.mass'" in capsys.readouterr().err
