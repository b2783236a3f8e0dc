"""The jaxsmc command line: outputs, contract and bad input."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from tiny_tuning import tiny

import jaxsmc
from jaxsmc.cli import build_parser, main, tune_config
from jaxsmc.cli.commands import tune_inputs
from jaxsmc.io import toml_dumps
from jaxsmc.tuner.config import base_raw


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "jaxsmc.cli", *args], capture_output=True, text=True)


def test_simulate_writes_the_contract(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["simulate", "--set", "sim.T=0.5", "--no-figures", "--out", str(out)]) == 0
    z = np.load(out / "trajectory.npz")
    assert z["t"].shape == (500,) and z["x"].shape == (500, 12) and z["U"].shape == (500, 4)
    for k in ("e", "S", "zeta1"):
        assert z[k].shape == (500, 6)
    np.testing.assert_allclose(z["t"], np.arange(500) * 1e-3, atol=1e-6)
    np.testing.assert_allclose(z["x"][0], [1, -1, 1, 0, 0, 0, 1, -1, 1, 0, 0, 0])
    m = json.loads((out / "metrics.json").read_text())
    assert m["diverged"] is False and set(m["errors"]) == {"x", "y", "z", "phi", "theta", "psi"}
    assert "wrote" in capsys.readouterr().out
    # the resolved config can be fed back
    assert (
        main(
            [
                "simulate",
                "--config",
                str(out / "config.toml"),
                "--no-figures",
                "--out",
                str(tmp_path / "again"),
            ]
        )
        == 0
    )
    np.testing.assert_array_equal(np.load(tmp_path / "again" / "trajectory.npz")["x"], z["x"])


def test_a_rotor_airframes_trajectory_holds_its_rotors_and_the_reference(tmp_path):
    out = tmp_path / "cf"
    assert (
        main(["simulate", "--preset", "crazyflie", "--set", "sim.T=0.2", "--no-figures", "--out", str(out)])
        == 0
    )
    z = np.load(out / "trajectory.npz")
    for k in ("omega_cmd", "omega", "thrust"):
        assert z[k].shape == (100, 4), k
    assert z["saturated"].shape == (100,) and z["r"].shape[0] == 100
    assert np.all(z["thrust"] <= 4 * 0.12 / 4 + 1e-6) and np.all(z["omega"] >= 746.0 - 1e-3)
    np.testing.assert_allclose(z["r"][:, :3], z["x"][:, [0, 2, 4]] - z["e"][:, :3], atol=1e-6)


def test_compare_runs_on_an_airframe_whose_anti_windup_needs_the_itsmc_integral(tmp_path, capsys):
    out = tmp_path / "cmp"
    assert main(["compare", "--preset", "crazyflie", "--set", "sim.T=0.2", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "note: lsmc: anti_windup 'backcalc'" in text and "note: tsmc: anti_windup 'backcalc'" in text
    assert (out / "table.md").stat().st_size > 0


def test_compare_writes_table_and_figures(tmp_path, capsys):
    out = tmp_path / "cmp"
    assert main(["compare", "--set", "sim.T=1", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "ASTLSMC   DIVERGED at t = 0.259 s" in text
    for f in (
        "table.md",
        "table.csv",
        "metrics.json",
        "config.toml",
        "fig_a_3d.png",
        "fig_b_position_errors.png",
        "fig_c_attitude_errors.png",
        "fig_d_tracking.png",
        "fig_e_gains_position.png",
        "fig_f_gains_attitude.png",
        "fig_g_inputs.png",
    ):
        assert (out / f).stat().st_size > 0, f
    table = (out / "table.md").read_text()
    assert "nan" not in table.lower() and "diverged at 0.259 s" in table


@pytest.mark.parametrize(
    "args,needle",
    [
        (["--preset", "nope"], "unknown preset 'nope'"),
        (["--surface", "fancy"], "invalid choice: 'fancy'"),
        (["--set", "sim.foo=1"], "unknown key 'sim.foo'"),
        (["--set", "gains.lam1=[1,2]"], "gains.lam1: expected 6 values, got 2"),
        (["--set", "gains.lam1=abc"], "gains.lam1: expected 6 values, got 'abc'"),
        (["--set", "sim.dt=-0.001"], "sim.dt: -0.001 is out of range"),
        (["--set", "sim.T=0"], "sim.T: 0 is out of range"),
        (["--set", "sim.T=1.0005"], "not a whole multiple of sim.dt"),
        (["--set", "plant.m=nan"], "plant.m: must be finite"),
        (["--set", "sim.T"], "--set expects KEY=VALUE"),
    ],
)
def test_bad_input_is_one_line_exit_2_and_writes_nothing(tmp_path, args, needle):
    out = tmp_path / "never"
    proc = _cli("simulate", *args, "--out", str(out))
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], proc.stderr
    assert not out.exists()


def test_help_shows_defaults():
    proc = _cli("simulate", "--help")
    assert proc.returncode == 0 and "(default: paper)" in proc.stdout


@pytest.mark.parametrize(
    "args,needle",
    [
        (["--segment", "7"], "--segment 7 must be 0 (automatic) or a positive divisor of the 100 steps"),
        (["--tile", "0"], "--tile must be positive, got 0"),
    ],
)
def test_bench_bad_tile_or_segment_is_one_line_exit_2(args, needle):
    proc = _cli("bench", "--horizon", "0.1", "--batches", "8", "--dtypes", "float32", *args)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], proc.stderr


def test_bench_reports_the_tile_and_segment_it_ran_and_restores_the_precision(capsys):
    import jax

    x64 = jax.config.jax_enable_x64
    assert (
        main(
            [
                "bench",
                "--horizon",
                "0.1",
                "--batches",
                "8",
                "--dtypes",
                "float32",
                "--tile",
                "2",
                "--segment",
                "20",
                "--repeats",
                "1",
                "--json",
            ]
        )
        == 0
    )
    rows = json.loads(capsys.readouterr().out)
    assert [(r["mode"], r["tile"], r["segment"]) for r in rows] == [("forward", 2, None), ("grad", 2, 20)]
    assert all(r["batch"] == 8 and r["steps"] == 100 and r["rate"] > 0 for r in rows)
    assert jax.config.jax_enable_x64 == x64  # a float32 bench must not switch the process's precision


def test_version():
    proc = _cli("--version")
    assert proc.returncode == 0 and proc.stdout == f"jaxsmc {jaxsmc.__version__}\n", proc.stderr
    assert jaxsmc.__version__ != "0+unknown"  # the installed distribution's


@pytest.mark.parametrize(
    "command",
    [
        ["simulate"],
        ["compare"],
        ["evaluate", "--scenarios", "4"],
        ["tune"],
        ["replay", "no_evaluation", "--scenario", "0"],
    ],
)
def test_out_naming_a_file_is_one_line_exit_2_and_writes_nothing(tmp_path, monkeypatch, capsys, command):
    monkeypatch.chdir(tmp_path)
    f = tmp_path / "taken"
    f.write_text("keep")
    for out, where in ((f, ""), (f / "sub", f" {f}")):
        assert main([*command, "--out", str(out)]) == 2
        err = capsys.readouterr().err.splitlines()
        assert err == [f"jaxsmc {command[0]}: error: --out {out}:{where} is a file, not a directory"]
        assert [p.name for p in tmp_path.iterdir()] == ["taken"] and f.read_text() == "keep"


def test_an_unwritable_out_is_one_line_exit_2_before_any_computation(tmp_path, monkeypatch, capsys):
    import os

    from jaxsmc.cli import commands

    real = os.access
    monkeypatch.setattr(commands.os, "access", lambda p, m: False if str(p) == str(tmp_path) else real(p, m))
    out = tmp_path / "run"
    assert main(["simulate", "--out", str(out)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err == [f"jaxsmc simulate: error: --out {out}: {tmp_path} is not writable (permission denied)"]
    assert not out.exists()


def test_tune_shares_the_common_options(tmp_path):
    g = tmp_path / "g.toml"
    g.write_text("[gains]\nlam1 = [100, 90, 80, 80, 80, 90]\n")
    args = build_parser().parse_args(
        ["tune", "--surface", "tsmc", "--set", "sim.dt=0.002", "--gains", str(g), "--preset", "paper"]
    )
    args.preset_given = True
    tc = tune_config(args)
    assert tc.base.surface == "tsmc" and tc.base.set == ("sim.dt=0.002",)
    raw = base_raw(tc, 1.0)
    assert raw["sim"]["dt"] == 0.002 and raw["gains"]["lam1"][0] == 100
    p = _cli("tune", "--resume", str(tmp_path), "--surface", "lsmc")
    assert p.returncode == 2 and "--resume takes every setting" in p.stderr


def test_tune_resume_continues_in_its_own_directory(tmp_path, monkeypatch):
    """--resume DIR needs no --out; a --out other than DIR is refused; a new run without --out
    goes to runs/tune."""
    monkeypatch.chdir(tmp_path)
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.toml").write_text(toml_dumps(tiny().to_dict()))

    def inputs(*argv):
        args = build_parser().parse_args(["tune", *argv])
        args.preset_given = False
        return tune_inputs(args)

    for argv in ([], ["--out", str(run)], ["--config", str(run / "config.toml")]):
        tc, out = inputs("--resume", str(run), *argv)
        assert out == run and tc == tiny()
    with pytest.raises(jaxsmc.ConfigError, match="leave --out out"):
        inputs("--resume", str(run), "--out", str(tmp_path / "elsewhere"))
    assert inputs()[1] == Path("runs/tune")


def test_tune_says_what_it_compiles_and_which_step_it_kept(tmp_path, capsys):
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(toml_dumps(tiny(baseline={"method": "none"}).to_dict()))
    assert main(["tune", "--config", str(cfg), "--out", str(tmp_path / "run")]) == 0
    captured = capsys.readouterr()
    text = captured.out + captured.err
    assert "validating the starting gains on 4 scenarios of 0.5 s" in text
    assert "step 1: compiling the gradient at horizon 0.3 s" in text
    assert "ETA after the next step" in text.split("step   2/4")[0]
    assert "ETA after the next step" not in text.split("step   2/4")[1]
    assert "selected: the gains of step" in text and "held-out evaluation: 2 gain sets" in text


def test_interrupted_evaluation_says_where_its_chunks_are(tmp_path, monkeypatch, capsys):
    from jaxsmc import workflows

    def interrupted(raw, out, **job):
        raise workflows.EvaluationInterrupted(out / "chunks", 2)

    monkeypatch.setattr(workflows, "run_evaluate", interrupted)
    with pytest.raises(SystemExit) as stop:
        main(["evaluate", "--scenarios", "4", "--out", str(tmp_path / "ev")])
    assert stop.value.code == 130
    chunks = tmp_path / "ev" / "chunks"
    assert capsys.readouterr().err == (
        f"\ninterrupted: 2 finished chunk(s) kept in {chunks}; run the same command again to continue\n"
    )
