"""Plug-ins from files outside the package, each with gains or parameters of its own, selected on
the packaged ``paper`` preset and run through ``simulate``, ``evaluate`` and ``tune``: a sliding
surface, a switching law without adaptive gains, a controller, a plant with a state and a
``[plant]`` section of its own, and a kind of ``[disturbance]`` section (tests/plugins/)."""

import json
import tomllib
from pathlib import Path

import numpy as np
import pytest
from tiny_tuning import tiny

from jaxsmc import registry
from jaxsmc.cli import main
from jaxsmc.io import toml_dumps

PLUGINS = Path(__file__).parent / "plugins"

CASES = {
    # stage: (plug-in file, what selects it on the preset, a gain the tuner tunes, tuning's base.surface)
    "surface": ("fast_tsmc.py", ["controller.surface=fast_tsmc", "gains.alpha=2"], "alpha", "fast_tsmc"),
    "switching": ("fixed_st.py", ["controller.switching=fixed_st"], "k1_fst", ""),
    "controller": ("pd_controller.py", ["controller.kind=pd"], "kp_pd", ""),
    "plant": ("battery_plant.py", ["plant.kind=battery_quad", "plant.sag=0.2"], "lam1", ""),
    "disturbance": (
        "bias_wind.py",
        ["disturbance.kind=bias", "disturbance.value=[0.5,0,0,0,0.1,0]"],
        "lam1",
        "",
    ),
}


@pytest.fixture(autouse=True)
def _registry_as_it_was():
    """The plug-ins a test registers are gone after it (later tests see the built-in stages)."""
    tables = [
        registry.SURFACES,
        registry.SWITCHING,
        registry.CONTROLLERS,
        registry.PLANTS,
        registry.ACTUATORS,
        registry.DISTURBANCES,
    ]
    before = [dict(t) for t in tables]
    yield
    for t, b in zip(tables, before):
        t.clear()
        t.update(b)


ADAPTIVE = {"surface": True, "switching": False, "controller": False, "plant": True, "disturbance": True}
RESOLVED = {  # what the written config.toml holds: the plug-in's selection and its own fields
    "surface": {("controller", "surface"): "fast_tsmc", ("gains", "alpha"): [2.0] * 6},
    "switching": {("controller", "switching"): "fixed_st", ("gains", "k2_fst"): [2.0] * 6},
    "controller": {("controller", "kind"): "pd", ("gains", "kd_pd"): [3.0, 3.0, 3.0, 20.0, 20.0, 20.0]},
    "plant": {("plant", "kind"): "battery_quad", ("plant", "sag"): 0.2, ("plant", "capacity"): 2.0},
    "disturbance": {("disturbance", "kind"): "bias", ("disturbance", "value"): [0.5, 0, 0, 0, 0.1, 0]},
}


def _run(command, stage, out, *extra):
    plugin, select, _, _ = CASES[stage]
    args = [command, "--plugin", str(PLUGINS / plugin), "--set", *select, "sim.T=0.3", "--out", str(out)]
    return main([*args, *extra])


@pytest.mark.parametrize("stage", CASES)
def test_a_plugin_runs_through_simulate_and_evaluate(stage, tmp_path):
    assert _run("simulate", stage, tmp_path / "sim", "--no-figures") == 0
    resolved = tomllib.loads((tmp_path / "sim" / "config.toml").read_text())
    for (section, key), value in RESOLVED[stage].items():
        assert resolved[section][key] == value, (section, key)
    traj = np.load(tmp_path / "sim" / "trajectory.npz")
    assert traj["x"].shape[1] == 12  # the plant's x0 layout (the battery's charge is its own)
    assert ("zeta1" in traj.files) == ADAPTIVE[stage]
    metrics = json.loads((tmp_path / "sim" / "metrics.json").read_text())
    assert not metrics["diverged"]

    assert _run("evaluate", stage, tmp_path / "eval", "--scenarios", "4", "--replays", "0") == 0
    summary = json.loads((tmp_path / "eval" / "summary.json").read_text())
    assert summary["n"] == 4 and summary["failure_rate"] == 0.0


@pytest.mark.parametrize(
    "stage",
    # the plant in the default run; the other three tune the same loop over their own gains
    [s if s == "plant" else pytest.param(s, marks=pytest.mark.slow) for s in CASES],
)
def test_a_plugin_runs_through_tune(stage, tmp_path):
    plugin, select, gain, surface = CASES[stage]
    registry.load_plugin_file(PLUGINS / plugin)  # the tuning config's base names the plug-in's stage
    tc = tiny(
        base={"preset": "paper", "surface": surface, "set": select},
        tune={"params": [gain], "bounds": {}},
        baseline={"method": "none"},
    )
    cfg = tmp_path / "tune.toml"
    cfg.write_text(toml_dumps(tc.to_dict()))
    out = tmp_path / "run"
    assert main(["tune", "--plugin", str(PLUGINS / plugin), "--config", str(cfg), "--out", str(out)]) == 0
    tuned = tomllib.loads((out / "gains.toml").read_text())["gains"]
    assert gain in tuned
    history = np.load(out / "gains_history.npz")[gain]  # the gain after every step
    assert history.shape[0] == tc.optim.steps and np.all(np.isfinite(history))
    assert not np.array_equal(history[0], history[-1])  # the optimiser moved it


def test_a_plugin_law_whose_gains_the_preset_cannot_supply_is_one_line_exit_2(tmp_path):
    """A law whose gain has no default, selected on a preset without it: one line naming the gain
    and the law, exit 2, before any computation (nothing written)."""
    import subprocess
    import sys

    plugin = tmp_path / "nodefault.py"
    plugin.write_text(
        (PLUGINS / "fixed_st.py")
        .read_text()
        .replace('"fixed_st"', '"nodefault_st"')
        .replace("(0.1, 100.0), 5.0,", "(0.1, 100.0),")  # k1_nd: no default
        .replace("k1_fst", "k1_nd")
        .replace("k2_fst", "k2_nd")
    )
    out = tmp_path / "never"
    proc = subprocess.run(
        [sys.executable, "-m", "jaxsmc.cli", "simulate", "--plugin", str(plugin)]
        + ["--set", "controller.switching=nodefault_st", "--out", str(out)],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2, proc.stderr
    lines = [ln for ln in proc.stderr.strip().splitlines() if not ln.startswith("note:")]
    assert len(lines) == 1, proc.stderr
    assert (
        "gains.k1_nd: missing" in lines[0] and "switching law 'nodefault_st' declares no default" in lines[0]
    )
    assert not out.exists()


def test_a_plugin_disturbance_of_zero_flies_as_the_paper_without_its_sine():
    """The bias kind at zero and the default sine kind at zero amplitude give the same rollout."""
    import jaxsmc

    registry.load_plugin_file(PLUGINS / "bias_wind.py")
    bias = jaxsmc.load("paper", overrides=["disturbance.kind=bias", "sim.T=0.5"])
    sine = jaxsmc.load("paper", overrides=["disturbance.amplitude=0", "sim.T=0.5"])
    assert bias["disturbance"] == {"kind": "bias", "value": [0.0] * 6}
    a, b = (jaxsmc.simulate(jaxsmc.build(r, np.float64)).traj.x for r in (bias, sine))
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    with pytest.raises(jaxsmc.ConfigError, match="unknown key 'disturbance.amplitude'"):
        jaxsmc.load("paper", overrides=["disturbance.kind=bias", "disturbance.amplitude=1"])
