"""The walk-through of docs/own-drone.md at a small size: a 250 g airframe from `jaxsmc airframe
init`, then simulate, a --quick tuning, an evaluation on rest starts and ASTITSMC against the PID on
the same scenarios, each one command that exits 0 and writes what the page says."""

import json

import numpy as np

from jaxsmc.cli import main

AIRFRAME = [
    "plant.m=0.25",
    "plant.Jx=1.2e-4",
    "plant.Jy=1.2e-4",
    "plant.Jz=2.2e-4",
    "actuator.kf=2e-7",
    "actuator.km=1.2e-9",
    "actuator.arm=0.08",
    "actuator.w_min=300",
    "actuator.w_max=2200",
    "actuator.tau_up=0.05",
    "actuator.tau_down=0.05",
]
TINY_TUNE = [
    "optim.steps=2",
    "optim.val_every=1",
    "optim.checkpoint_every=1",
    "scenarios.family=rest",
    "scenarios.batch=2",
    "scenarios.val=2",
    "scenarios.test=2",
    "eval.T=1",
]


def test_a_new_250_g_airframe_from_file_to_comparison(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["airframe", "init", "my250.toml", "--from", "crazyflie", "--set", *AIRFRAME]) == 0
    assert "250 g, thrust-to-weight 1.58" in capsys.readouterr().out
    short = ["--set", "sim.T=1"]
    assert main(["simulate", "--preset", "my250.toml", *short, "--no-figures", "--out", "out/sim"]) == 0
    assert (tmp_path / "out/sim/trajectory.npz").exists()
    assert main(["tune", "--preset", "my250.toml", "--quick", "--set", *TINY_TUNE, "--out", "runs/q"]) == 0
    meta = (tmp_path / "runs/q/gains.toml").read_text()
    assert 'airframe = "my250.toml"' in meta
    args = ["--preset", "my250.toml", *short, "--family", "rest", "--scenarios", "4"]
    assert main(["evaluate", *args, "--replays", "0", "--out", "out/eval"]) == 0
    assert json.loads((tmp_path / "out/eval/summary.json").read_text())["n"] == 4
    cmp = [
        "compare",
        *args,
        "--controllers",
        "itsmc:runs/q/gains.toml,pid",
        "--no-figures",
        "--out",
        "out/cmp",
    ]
    assert main(cmp) == 0
    table = (tmp_path / "out/cmp/table.md").read_text()
    assert "| ASTITSMC (gains) |" in table and "| PID |" in table
    a = np.load(tmp_path / "out/cmp/astitsmc_gains/results.npz")
    b = np.load(tmp_path / "out/cmp/pid/results.npz")
    np.testing.assert_array_equal(a["seed"], b["seed"])
