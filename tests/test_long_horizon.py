"""The long-horizon check (jaxsmc.batch.long_horizon): the projected adaptive law keeps zeta1 at its
bound, a controller without adaptive gains reports none, the chattering windows are the total
variation of U2 + U3 per second, and bad horizons are refused before any work."""

import json

import numpy as np
import pytest

import jaxsmc
from jaxsmc.batch import long_horizon as LH
from jaxsmc.cli import main
from jaxsmc.sim.config import ConfigError


@pytest.fixture(scope="module")
def crazyflie():
    cfg = jaxsmc.build(jaxsmc.load("crazyflie"))
    return LH.check(LH.at_horizon(cfg, 20.0), starts=2)


def test_the_projected_law_holds_zeta1_at_its_bound_and_the_check_passes(crazyflie):
    r = crazyflie
    bound = float(np.max(np.asarray(jaxsmc.build(jaxsmc.load("crazyflie")).gains["zeta1_max"])))
    assert r["failed"] == 0 and r["t_fail"] == []
    assert len(r["zeta1_end"]) == 2 and max(r["zeta1_end"]) <= bound * (1 + 1e-6)
    assert r["ok"] == (r["chatter_ratio_median"] <= LH.RATIO_BOUND)
    np.testing.assert_allclose(r["chatter_ratio"], np.asarray(r["chatter_last"]) / r["chatter_first"])
    assert "2 rest starts: 0 failed" in LH.line(r) and "| a | 0/2 |" in LH.markdown({"a": r})


def test_the_chattering_windows_are_the_total_variation_per_second():
    cfg = LH.at_horizon(jaxsmc.build(jaxsmc.load("paper-rotors", overrides=["controller.kind=pid"])), 20.0)
    r = LH.check(cfg, starts=1, window=10.0)
    assert r["zeta1_end"] is None and r["zeta1_at_window"] is None  # the PID has no adaptive gains
    # the same start, flown by hand: the first window's total variation of U2 + U3 over 10 s
    from jaxsmc.batch import families
    from jaxsmc.batch import scenarios as S

    spec = families.validate_spec({"rest": {"offset": [-1.0, 1.0]}, "paper": {"amplitude": [1.0, 1.0]}})
    U = np.asarray(jaxsmc.simulate(S.apply(cfg, S.sample(S.split_key(0, "test"), spec, 1))).traj.U)[..., 0]
    w = round(10.0 / cfg.sim.dt)
    tv = np.abs(np.diff(U[:, 1])) + np.abs(np.diff(U[:, 2]))
    np.testing.assert_allclose(r["chatter_first"][0], tv[:w].sum() / 10.0, rtol=1e-6)
    np.testing.assert_allclose(r["chatter_last"][0], tv[-w:].sum() / 10.0, rtol=1e-6)


def test_short_or_fractional_horizons_are_refused():
    cfg = jaxsmc.build(jaxsmc.load("crazyflie"))
    with pytest.raises(ConfigError, match="at least 20 s"):
        LH.check(cfg, starts=2)  # the preset's 10 s
    with pytest.raises(ConfigError, match="not a whole number"):
        LH.at_horizon(cfg, 20.0005)


def test_evaluate_takes_the_check_and_refuses_a_short_one_before_work(tmp_path, capsys):
    out = tmp_path / "e"
    args = ["evaluate", "--preset", "crazyflie", "--scenarios", "2"]
    assert main([*args, "--long", "5", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "--long: 0 (none) or at least 20 s, got 5" in err and len(err.splitlines()) == 1
    assert not (out / "summary.json").exists()
    args = ["evaluate", "--preset", "crazyflie", "--set", "sim.T=1", "--scenarios", "2", "--family", "rest"]
    assert main([*args, "--replays", "0", "--long", "20", "--long-starts", "1", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "long horizon 20 s, 1 rest starts: 0 failed" in printed
    assert "worst: #" in printed and f"replay one: jaxsmc replay {out} --scenario " in printed
    r = json.loads((out / "long_horizon.json").read_text())
    assert r["T"] == 20.0 and r["starts"] == 1
