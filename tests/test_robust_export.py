"""jaxsmc attack end to end at toy size: exported scenarios respect their bounds (|d| and |d'|
on a dense grid), a replay of an exported file gives the reported cost to 1e-6 in float64, bad
input is one line with exit code 2, an interrupted attack keeps its worst and continues."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsmc.cli import main
from jaxsmc.robust import export as X
from jaxsmc.robust import sets as Z
from jaxsmc.workflows import attack_job as AJ

TOY = ["--set", "sim.T=0.25", "--K", "2", "--J", "1", "--starts", "4", "--budget", "8", "--keep", "2"]


@pytest.fixture(scope="module")
def attacked(tmp_path_factory):
    out = tmp_path_factory.mktemp("attack")
    bounds = out / "set.toml"
    bounds.write_text(
        "[disturbance]\nD = [1.0, 0.5, 0.8, 0.2, 0.2, 0.1]\nD_rate = 2.0\nstep_time = [0.05, 0.2]\n"
        "[model]\nmass = [-0.1, 0.1]\n[noise]\nposition = 0.01\n"
    )
    args = ["attack", *TOY, "--x64", "--bounds", str(bounds), "--method", "gradient,random,cmaes"]
    args += ["--popsize", "4", "--out", str(out / "a")]
    assert main(args) == 0
    return out / "a"


def test_outputs_and_table(attacked):
    files = sorted(p.name for p in (attacked / "worst").glob("*.toml"))
    assert files == [f"{m}_{r:02d}.toml" for m in ("cmaes", "gradient", "random") for r in range(2)]
    table = (attacked / "table.md").read_text()
    assert "| rollouts | gradient | random | cmaes |" in table
    summary = json.loads((attacked / "summary.json").read_text())
    assert set(summary["methods"]) == {"gradient", "random", "cmaes"}
    assert (attacked / "fig_cost_vs_budget.png").stat().st_size > 0
    assert (attacked / "fig_worst_trajectories.png").stat().st_size > 0


def test_every_exported_scenario_respects_its_bounds(attacked):
    for f in (attacked / "worst").glob("*.toml"):
        sc = X.read(f)
        dset, p = sc["set"], sc["point"]
        b = Z.bounds_of(dset, p)
        assert np.all(b["level"] <= np.asarray(dset.D)[:, None]), f.name
        assert np.all(b["slope"] <= np.asarray(dset.D_rate)[:, None]), f.name
        lo, hi = dset.box()
        for k in Z.FLOATS:
            v = np.asarray(getattr(p, k))
            assert np.all(v >= lo[k][..., None]) and np.all(v <= hi[k][..., None]), (f.name, k)
        dist = Z.disturbance(dset, p, jnp.float64)
        state = dist.init(jnp.float64, (1,))
        t = jnp.linspace(0.0, 0.25, 2501)
        d = np.asarray(jax.vmap(lambda s, f=dist, z=state: f(s, z))(t))[..., 0]  # (n, 6)
        rate = np.diff(d, axis=0) / float(t[1] - t[0])
        assert np.all(np.abs(d) <= np.asarray(dset.D) * (1 + 1e-12))
        assert np.all(np.abs(rate) <= np.asarray(dset.D_rate) * (1 + 1e-6))


def test_replay_gives_the_reported_cost_in_float64(attacked, capsys):
    for f in sorted((attacked / "worst").glob("*_00.toml")):
        res = AJ.run_replay_scenario(f, attacked / f"replay_{f.stem}", figures=False)
        assert abs(res["value"] - res["reported"]) <= 1e-6 * max(1.0, abs(res["reported"])), f.name
    assert main(["replay", str(attacked / "worst" / "gradient_00.toml"), "--out", str(attacked / "r")]) == 0
    assert "reported" in capsys.readouterr().out


@pytest.mark.parametrize(
    "extra, needle",
    [
        (["--omega", "3", "1"], "disturbance.omega: min 3 > max 1"),
        (["--D", "-1"], "disturbance.D[0]: -1 is out of range; expected 6 numbers in [0, inf)"),
        (["--budget", "2"], "smaller than one population"),
        (["--cost", "itea"], "unknown cost 'itea'"),
        (["--method", "gradient,bayes"], "unknown method 'bayes'"),
    ],
)
def test_bad_input_is_one_line_exit_2(tmp_path, capsys, extra, needle):
    out = tmp_path / "a"
    assert main(["attack", *TOY, *extra, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1
    assert not (out / "worst").exists()


def test_bad_bounds_file_is_one_line_exit_2(tmp_path, capsys):
    f = tmp_path / "set.toml"
    f.write_text("[model]\nmass = [0.3, -0.3]\n")
    assert main(["attack", *TOY, "--bounds", str(f), "--out", str(tmp_path / "a")]) == 2
    assert "model.mass: min 0.3 > max -0.3" in capsys.readouterr().err


@pytest.mark.slow
def test_interrupted_attack_keeps_its_worst_and_says_how_to_continue(tmp_path, monkeypatch, capsys):
    from jaxsmc.robust import attack as A

    real = A.Context.grad
    calls = []

    def grad_then_stop(self, p):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(self, p)

    monkeypatch.setattr(A.Context, "grad", grad_then_stop)
    out = tmp_path / "a"
    args = ["attack", *TOY, "--method", "gradient", "--no-figures", "--out", str(out)]
    with pytest.raises(SystemExit) as stop:
        main(args)
    assert stop.value.code == 130
    err = capsys.readouterr().err
    assert "--resume" in err and "worst so far" in err
    assert (out / "worst" / "gradient_00.toml").exists() and (out / "attack_state.npz").exists()
    monkeypatch.setattr(A.Context, "grad", real)
    assert main([*args, "--resume"]) == 0
    assert "| 8 |" in (out / "table.md").read_text()
