"""Controllers compared on the same scenarios (jaxsmc compare --controllers ... --scenarios N): one
scenario set for all, the joint table, each controller's evaluation replayable; the airframes'
packaged PID (settings and tuned gains) behind controller.kind = "pid"; bad input named."""

import tomllib
from importlib import resources

import numpy as np
import pytest

import jaxsmc
from jaxsmc.cli import main
from jaxsmc.workflows import compare_set as CS


def test_the_controllers_fly_the_same_scenarios_and_share_one_table(tmp_path, capsys):
    out = tmp_path / "c"
    args = ["compare", "--preset", "crazyflie", "--controllers", "itsmc,pid", "--scenarios", "4"]
    assert main([*args, "--set", "sim.T=0.5", "--no-figures", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "| ASTITSMC | 0/4 |" in text and "| PID | 0/4 |" in text
    a, b = (np.load(out / d / "results.npz") for d in ("astitsmc", "pid"))
    for col in ("index", "seed", "rest.offset[0]", "paper.amplitude"):
        np.testing.assert_array_equal(a[col], b[col])
    assert (out / "table.md").read_text().count("|") > 20 and (out / "table.csv").exists()
    assert not np.array_equal(a["itae.x"], b["itae.x"])  # two controllers, not one twice


def test_one_run_per_controller_without_scenarios(tmp_path):
    out = tmp_path / "c"
    assert main(["compare", "--controllers", "itsmc,lsmc", "--set", "sim.T=0.3", "--out", str(out)]) == 0
    table = (out / "table.md").read_text()
    assert "ASTITSMC" in table and "ASTLSMC" in table and "ASTTSMC" not in table


def test_pid_on_an_airframe_takes_its_packaged_settings_and_gains(capsys, monkeypatch):
    from jaxsmc.sim import config

    monkeypatch.setattr(config, "_SAID", set())  # said once per process
    raw = jaxsmc.load("crazyflie", overrides=["controller.kind=pid"])
    f = resources.files("jaxsmc").joinpath("presets", "controllers", "crazyflie-pid.toml")
    data = tomllib.loads(f.read_text())
    assert raw["controller"]["limits"] is True and raw["controller"]["tilt_yaw"] == "measured"
    for k, v in data["gains"].items():
        np.testing.assert_allclose(raw["gains"][k], v)
    assert "its own settings and gains (crazyflie-pid.toml)" in capsys.readouterr().err
    # a --set after the kind still applies; a gains file replaces the packaged gains
    assert (
        jaxsmc.load("crazyflie", overrides=["controller.kind=pid", "controller.limits=false"])["controller"][
            "limits"
        ]
        is False
    )


def test_pid_on_a_file_airframe_says_it_has_no_packaged_gains(tmp_path, capsys, monkeypatch):
    from jaxsmc.sim import config

    monkeypatch.setattr(config, "_SAID", set())
    f = tmp_path / "mine.toml"
    f.write_text('extends = "crazyflie"\n[plant]\nm = 0.031\n')
    jaxsmc.load(str(f), overrides=["controller.kind=pid"])
    assert "no pid file of its own (NAME-pid.toml beside it)" in capsys.readouterr().err


@pytest.mark.parametrize(
    "extra, needle",
    [
        (["--controllers", "itsmc,mpc"], "unknown controller or surface 'mpc'"),
        (["--controllers", "itsmc", "--gains", "x.toml"], "drop --gains"),
        (["--controllers", "itsmc,itsmc"], "'ASTITSMC' given twice"),
        (["--controllers", "itsmc", "--scenarios", "2", "--family", "nosuch"], "nosuch"),
    ],
)
def test_bad_controllers_are_one_line_exit_2(tmp_path, capsys, extra, needle):
    assert main(["compare", *extra, "--out", str(tmp_path / "c")]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1, err


def test_the_worst_scenario_is_the_earliest_failure():
    cols = {
        "index": np.arange(3),
        "diverged": np.array([False, True, True]),
        "t_div": np.array([np.inf, 5.0, 2.0]),
        **{f"rmse.{c}": np.ones(3) for c in "xyz"},
        **{f"itae.{c}": np.array([1.0, 9.0, 9.0]) for c in "xyz"},
        "tv_rate.U2": np.ones(3),
        "tv_rate.U3": np.ones(3),
        "effort.U1": np.ones(3),
    }
    r = CS.row(cols)
    assert r["failures"] == 2 and r["worst"] == {"index": 2, "why": "fails at 2.00 s"}
    assert r["itae"] == 3.0 and r["saturated"] is None
