"""Gain tuning: reparameterisation, surrogate and controller gradients, the training gradient of a
run (both modes), the tuning namespace and the tuning job end to end. The config, the cost and the
loop have their own test modules (test_tuner_*.py)."""

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
from tiny_tuning import ES_MINMAX, tiny

import jaxsmc
from jaxsmc.batch import families
from jaxsmc.batch import scenarios as S
from jaxsmc.control import surrogates
from jaxsmc.sim.config import ConfigError
from jaxsmc.tuner import reparam as R
from jaxsmc.tuner import tuning as TU


def test_reparam_round_trips_and_respects_bounds():
    params = R.make_params(["lam1", "gam1", "lam_t", "wn"], {"lam1": [2.0, 300.0]})
    rng = np.random.default_rng(0)
    for p in params:
        v = rng.uniform(p.lo, p.hi, 6) if p.name != "wn" else np.array(rng.uniform(p.lo, p.hi))
        u = R.to_u(v, p)
        np.testing.assert_allclose(np.asarray(R.from_u(jnp.asarray(u), p)), v, rtol=1e-10)
        ext = np.asarray(R.from_u(jnp.array([-40.0, -5.0, 0.0, 5.0, 40.0]), p))
        assert np.all(ext >= p.lo) and np.all(ext <= p.hi)
    with pytest.raises(ConfigError, match="strictly inside"):
        R.to_u(np.full(6, 300.0), params[0])


def test_wn_is_the_sliding_mode_controllers_own_tuned_parameter(tmp_path):
    """``wn`` is a ``[controller]`` field of the sliding-mode cascade, a leaf of
    ``Config.controller_leaves`` that a tuning sets; the PID has none to tune; the old
    ``[command_filter]`` is an error naming the new place, in a config and in a gains file."""
    from jaxsmc.sim import gains_file
    from jaxsmc.sim.config import tunable_specs, validate

    raw = jaxsmc.load("paper", overrides=["controller.wn=150"])
    cfg = jaxsmc.build(raw, np.float64)
    assert float(cfg.controller_leaves.wn) == 150.0 and "wn" not in cfg.gains
    (p,) = R.make_params(["wn"], {}, tunable_specs(raw))
    tuned = R.apply(cfg, (p,), {"wn": jnp.asarray(R.to_u(300.0, p))})
    assert float(tuned.controller_leaves.wn) == pytest.approx(300.0, rel=1e-12)
    assert jax.tree.all(jax.tree.map(lambda a, b: bool(np.all(a == b)), tuned.gains, cfg.gains))
    with pytest.raises(ConfigError, match="'wn' is not a tunable gain"):
        R.make_params(["wn"], {}, tunable_specs(jaxsmc.load("pid")))
    with pytest.raises(ConfigError, match="command_filter.wn: moved to controller.wn"):
        jaxsmc.load("paper", overrides=["command_filter.wn=100"])
    with pytest.raises(ConfigError, match="command_filter.wn: moved to controller.wn"):
        validate({**raw, "command_filter": {"wn": 100.0}})
    old = tmp_path / "old.toml"
    old.write_text("[gains]\nlam1 = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]\n[command_filter]\nwn = 100.0\n")
    with pytest.raises(ConfigError, match=r"\[command_filter\] wn moved to \[controller\] wn"):
        gains_file.apply_gains_file(raw, old)
    new = tmp_path / "new.toml"
    new.write_text("[gains]\nlam1 = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]\n[controller]\nwn = 100.0\n")
    assert gains_file.apply_gains_file(raw, new)["controller"]["wn"] == 100.0


@pytest.mark.parametrize(
    "names,bounds,needle",
    [
        (["lam9"], {}, "'lam9' is not a tunable gain"),
        (["lam1"], {"lam1": [5.0, 5.0]}, "low 5 must be below high 5"),
        (["gam1"], {"gam1": [0.2, 1.2]}, "exponent must stay in (0, 1)"),
        (["eps"], {"eps": [-1.0, 3.0]}, "gain must stay positive"),
        (["lam1"], {"tau": [1.0, 2.0]}, "'tau' is not among tune.params"),
    ],
)
def test_bad_parameter_specs(names, bounds, needle):
    with pytest.raises(ConfigError, match=needle.replace("(", r"\(").replace(")", r"\)")):
        R.make_params(names, bounds)


@pytest.mark.parametrize("mode", ["ste", "smooth"])
def test_surrogate_gradients_at_zero_are_the_surrogates(mode):
    """At x = 0: d sig(x)^γ / dx = δ^(γ-1) (of x (x² + δ²)^((γ-1)/2)), d/dγ = 0 (sig(0) = 0 for
    every γ) and d sign(x) / dx = 1/φ (of tanh(x/φ)); the exact mode's subgradient is 0."""
    ops = surrogates.make(mode)
    z = jnp.zeros((6,))
    for a in (0.5, 0.8, 0.95):
        g = jax.grad(lambda x, a=a: jnp.sum(ops.sig(x, a)))(z)
        ga = jax.grad(lambda aa: jnp.sum(ops.sig(z, aa)))(jnp.full((6,), a))
        np.testing.assert_allclose(np.asarray(g), np.asarray(surrogates.DEFAULT_DELTA) ** (a - 1), rtol=1e-12)
        np.testing.assert_array_equal(np.asarray(ga), 0.0)
    g = jax.grad(lambda x: jnp.sum(ops.sign(x)))(z)
    np.testing.assert_allclose(np.asarray(g), 1.0 / np.asarray(surrogates.DEFAULT_PHI), rtol=1e-6)
    exact = jax.grad(lambda x: jnp.sum(surrogates.EXACT.sig(x, 0.5)))(z)
    np.testing.assert_array_equal(np.asarray(exact), 0.0)


def _hover_thrust_cost(mode, x0):
    """Gains -> sum U² of the controller's second step, hovering at (0, 0, 1) from ``x0``, float64."""
    raw = jaxsmc.sim.config.apply_overrides(
        jaxsmc.load("paper"),
        {
            "reference.kind": "hover",
            "reference.target": [0, 0, 1.0],
            "disturbance.amplitude": 0.0,
            "sim.x0": x0,
        },
    )
    cfg = dataclasses.replace(
        jaxsmc.build(jaxsmc.sim.config.validate(raw), np.float64), ops=surrogates.make(mode)
    )
    ctrl = jaxsmc.Cascade("itsmc", ops=cfg.ops)

    def U(gains):
        p = dataclasses.replace(cfg.controller_params(), gains=gains)
        cs = ctrl.init(cfg.x0, 0.0, cfg.reference, p)
        cs = ctrl.step(cs, cfg.x0, 0.0, cfg.reference, p, 1e-3).state
        return jnp.sum(ctrl.step(cs, cfg.x0, 1e-3, cfg.reference, p, 1e-3).u ** 2)

    return cfg.gains, U


@pytest.mark.parametrize("mode", ["exact", "ste", "smooth"])
def test_controller_gradient_at_equilibrium_is_zero(mode):
    """At hover with e = ė = S = 0 every gain multiplies a zero error or surface, so the gradient
    of U with respect to every gain is exactly 0 (finite, in every mode: sig and sign at 0)."""
    gains, U = _hover_thrust_cost(mode, [0, 0, 0, 0, 1.0, 0, 0, 0, 0, 0, 0, 0])
    for name, a in jax.grad(U)(gains).items():
        np.testing.assert_array_equal(np.asarray(a), 0.0, err_msg=name)


def test_smooth_controller_gradient_off_equilibrium_matches_central_differences():
    """Off the equilibrium, in the smooth mode (a differentiable controller), the gradient of U in
    the gains equals central differences (float64, steps 1e-5 relative)."""
    gains, U = _hover_thrust_cost("smooth", [0.02, 0, -0.01, 0, 1.03, 0, 0.01, -0.02, 0.015, 0, 0, 0])
    flat, unravel = jax.flatten_util.ravel_pytree(gains)
    g = np.asarray(jax.flatten_util.ravel_pytree(jax.grad(U)(gains))[0])
    f = jax.jit(lambda v: U(unravel(v)))
    h = 1e-5 * np.maximum(1.0, np.abs(np.asarray(flat)))
    fd = np.array(
        [(f(flat.at[i].add(h[i])) - f(flat.at[i].add(-h[i]))) / (2 * h[i]) for i in range(flat.size)]
    )
    assert np.count_nonzero(g) >= 20  # the surfaces' and switching laws' gains all act here
    np.testing.assert_allclose(g, fd, rtol=1e-6, atol=1e-8 * np.abs(g).max())


def test_smooth_gradient_matches_central_differences():
    """float64, short horizon, smooth surrogate: AD gradient in u equals central differences."""
    jax.config.update("jax_enable_x64", True)
    tc = tiny(optim={"surrogate": "smooth", "horizons": [[0, 0.2]]})
    run = TU.Run(tc, jax.devices()[:1])
    T = 0.2
    base = run.surrogate_cfg(T, train=False)
    sc = run.train_batch(0)
    cost = TU.make_cost(tc, run.norm("train", run.pad(4), T))

    @jax.jit
    def loss(u):
        m = jaxsmc.rollout(S.apply(R.apply(base, run.params, u), sc), store=False).metrics
        return jnp.mean(cost(m)[0])

    u0 = run.u0
    g = jax.grad(loss)(u0)
    flat, unravel = jax.flatten_util.ravel_pytree(u0)
    gflat = np.asarray(jax.flatten_util.ravel_pytree(g)[0])
    h = 1e-5
    fd = np.array(
        [
            (loss(unravel(flat.at[i].add(h))) - loss(unravel(flat.at[i].add(-h)))) / (2 * h)
            for i in range(flat.size)
        ]
    )
    scale = np.max(np.abs(gflat))
    big = np.abs(fd) > 1e-6 * scale
    assert big.sum() >= 24  # most parameters matter over 0.2 s
    np.testing.assert_allclose(gflat[big], fd[big], rtol=1e-4)
    np.testing.assert_allclose(gflat[~big], fd[~big], atol=1e-6 * scale)


@pytest.mark.parametrize(
    "family",
    [f if f == "mixed" else pytest.param(f, marks=pytest.mark.slow) for f in ["mixed", *families.FAMILIES]],
)
def test_surrogate_gradients_finite_for_every_family(family):
    """The straight-through forward pass is the exact controller's: at the starting gains on the
    normalisers' own batch the training loss is the exact training cost; its gradient is finite
    and not zero."""
    tc = tiny(scenarios={"family": family})
    run = TU.Run(tc, jax.devices()[:2])
    loss, terms, g = run.value_and_grad(run.u0, 0)
    T, n = run.horizon(0), run.pad(tc.scenarios.batch)
    m = run.evaluate(run.u0, "train", n, T, train=True)
    cost = TU.make_cost(tc, run.norm("train", n, T, train=True), train=True)
    total, exact = cost(jax.tree.map(jnp.asarray, m))
    assert float(loss) == pytest.approx(float(jnp.mean(total)), rel=1e-5)
    assert float(terms["chatter"]) == pytest.approx(float(jnp.mean(exact["chatter"])), rel=1e-5)
    leaves = [np.asarray(a) for a in jax.tree.leaves(g)]
    assert all(np.all(np.isfinite(a)) for a in leaves) and any(np.any(a != 0) for a in leaves)


def test_a_pid_base_is_tuned_on_its_own_gains():
    tc = tiny(base={"preset": "pid", "surface": ""}, tune={"params": ["kp", "kd"], "bounds": {}})
    run = TU.Run(tc, jax.devices()[:2])
    assert [p.name for p in run.params] == ["kp", "kd"] and run.controller == "pid"
    loss, terms, g = run.value_and_grad(run.u0, 0)
    assert float(terms["tracking"]) == pytest.approx(1.0, rel=1e-4)  # normalised by itself
    assert set(g) == {"kp", "kd"} and all(np.all(np.isfinite(a)) and np.any(a != 0) for a in g.values())


def test_toy_double_integrator_super_twisting_tuning_reduces_cost():
    """ẍ = u + d, S = ẋ + c x, u = -c ẋ - k1 sig(S)^½ + v, v̇ = -k2 sign(S): tune log k1, log k2."""
    ops = surrogates.make("ste", phi=(0.05,), delta=(0.01,))
    dt, n, c = 1e-3, 1500, 3.0

    def cost(logk):
        k1, k2 = jnp.exp(logk)

        def step(s, i):
            x, xd, v, J, up = s
            S_ = xd + c * x
            u = -c * xd - k1 * ops.sig(S_[None], 0.5)[0] + v
            d = 0.8 * jnp.sin(2.0 * i * dt)
            return (
                x + dt * xd,
                xd + dt * (u + d),
                v - dt * k2 * ops.sign(S_[None])[0],
                J + dt * x * x + 1e-4 * jnp.abs(u - up),
                u,
            ), None

        s0 = (jnp.float64(1.0), jnp.float64(0.0), jnp.float64(0.0), jnp.float64(0.0), jnp.float64(0.0))
        return jax.lax.scan(step, s0, jnp.arange(n))[0][3]

    vg = jax.jit(jax.value_and_grad(cost))
    logk = jnp.log(jnp.array([0.5, 0.5]))
    opt = optax.adam(0.1)
    st = opt.init(logk)
    first, _ = vg(logk)
    for _ in range(40):
        val, g = vg(logk)
        upd, st = opt.update(g, st)
        logk = optax.apply_updates(logk, upd)
    assert float(vg(logk)[0]) < 0.6 * float(first)


SCRIPTS = ["tune_default.py", "fair_comparison.py", "pareto_chattering.py", "robust_compare.py"]


@pytest.mark.slow
@pytest.mark.parametrize("script", SCRIPTS)
def test_tuning_scripts_run_at_smoke_size(script, tmp_path):
    here = Path(__file__).parents[1] / "tuning"
    p = subprocess.run(
        [sys.executable, str(here / script), "--quick"], cwd=tmp_path, capture_output=True, text=True
    )
    assert p.returncode == 0, p.stderr[-3000:]
    if script == "fair_comparison.py":
        rows = json.loads((tmp_path / "runs/fair_comparison/fair_comparison.json").read_text())
        assert set(rows) == {"itsmc", "lsmc", "tsmc", "pid"}
        assert all("tuned (gradient)" in r for r in rows.values())  # every controller tuned
        assert "start gains" in rows["lsmc"]  # from tuning/lsmc_start.toml
        assert (tmp_path / "runs/fair_comparison/compare_tuned/table.md").exists()
    if script == "robust_compare.py":
        rows = {r["gains"]: r for r in json.loads((tmp_path / "runs/robust/results.json").read_text())}
        fine = {"cvar-fine-tuned", "minmax-fine-tuned", "minmax-cmaes-tuned", "nominal-continued"}
        assert set(rows) == {"paper", "nominal-tuned", *fine}
        assert all(r["attack_worst_itae"] > 0 and r["heldout_failures"] == 0 for r in rows.values())
    if script == "pareto_chattering.py":
        assert (tmp_path / "runs/pareto_chattering/pareto.png").exists()


@pytest.mark.slow
def test_chatter_gradient_script_prints_its_table(tmp_path):
    """tuning/chatter_gradient.py at smoke size from the paper gains (a checkpoint of run.u0):
    one row per step length, the predicted change -h |g_c| < 0, every measured change finite;
    a checkpoint without the tuned parameters is refused by name."""
    sys.path.insert(0, str(Path(__file__).parents[1] / "tuning"))
    import robust_compare
    from _common import load

    from jaxsmc.tuner.config import validate
    from jaxsmc.tuner.run import Run

    args = robust_compare.parser().parse_args(["--quick"])
    run = Run(validate(robust_compare.small(load("default.toml"), args)), jax.devices(), log=lambda s: None)
    ck = tmp_path / "checkpoint.npz"
    np.savez(ck, **{f"u.{k}": np.asarray(v) for k, v in run.u0.items()})
    script = Path(__file__).parents[1] / "tuning" / "chatter_gradient.py"
    cmd = [sys.executable, str(script), str(ck), "--quick"]
    p = subprocess.run(cmd, capture_output=True, text=True)
    assert p.returncode == 0, p.stderr[-3000:]
    rows = [line.split("|")[1:-1] for line in p.stdout.splitlines() if line.startswith("| 0")]
    assert len(rows) == 4
    for _h, pred, *measured in rows:
        assert float(pred) < 0 and all(np.isfinite(float(m)) for m in measured)
    # the paper's zeta1 starts below its floor and grows at eta, whatever the tuned gains, for
    # longer than the smoke size's 0.3 s: the adapt term has no gradient, and the script says so
    p = subprocess.run([*cmd, "--term", "adapt"], capture_output=True, text=True)
    assert p.returncode == 0 and "adapt term's gradient is zero" in p.stdout, p.stderr[-3000:]
    np.savez(ck, other=np.zeros(1))
    p = subprocess.run(cmd, capture_output=True, text=True)
    assert p.returncode != 0 and "no u.lam1" in p.stderr


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "jaxsmc.cli", *args], capture_output=True, text=True)


def test_tune_cli_end_to_end_and_gains_load_everywhere(tmp_path):
    from jaxsmc.io import toml_dumps

    cfgf = tmp_path / "tiny.toml"
    cfgf.write_text(toml_dumps(tiny().to_dict()))
    out = tmp_path / "run"
    p = _cli("tune", "--config", str(cfgf), "--out", str(out))
    assert p.returncode == 0, p.stderr
    for f in (
        "config.toml",
        "history.csv",
        "checkpoint.npz",
        "gains.toml",
        "gains_baseline.toml",
        "heldout.json",
        "report.md",
        "fig_loss.png",
        "fig_gains.png",
    ):
        assert (out / f).exists(), f
    table = json.loads((out / "heldout.json").read_text())
    assert set(table) == {"paper", "tuned (gradient)", "CMA-ES baseline"}
    for k in ("tracking", "tracking_ise", "tracking_itae"):
        assert table["paper"][k]["mean"] == pytest.approx(1.0, rel=1e-5), k
    kind = tiny().cost.tracking
    for row in table.values():  # the cost's measure is one of the two reported
        assert row["tracking"] == pytest.approx(row[f"tracking_{kind}"], rel=1e-6)
    g = str(out / "gains.toml")
    for cmd in (
        ["simulate", "--no-figures"],
        ["compare"],
        ["evaluate", "--scenarios", "4", "--replays", "0"],
    ):
        p = _cli(*cmd, "--gains", g, "--set", "sim.T=0.2", "--out", str(tmp_path / cmd[0]))
        assert p.returncode == 0, (cmd, p.stderr)
    # resume with another config is refused; an existing run is not overwritten
    other = tmp_path / "other.toml"
    other.write_text(toml_dumps(tiny(optim={"lr": 0.01}).to_dict()))
    p = _cli("tune", "--config", str(other), "--resume", str(out))
    assert p.returncode == 2 and "another config" in p.stderr
    p = _cli("tune", "--config", str(cfgf), "--out", str(out))
    assert p.returncode == 2 and "--resume" in p.stderr


def test_forward_mode_gradient_equals_reverse_mode():
    jax.config.update("jax_enable_x64", True)
    grads = {}
    for mode in ("reverse", "forward"):
        tc = tiny(
            optim={"surrogate": "smooth", "horizons": [[0, 0.1]], "gradient": mode},
            tune={"params": ["lam1", "tau"]},
        )
        run = TU.Run(tc, jax.devices()[:1])
        loss, _, g = run.value_and_grad(run.u0, 0)
        grads[mode] = (float(loss), g)
    assert grads["reverse"][0] == pytest.approx(grads["forward"][0], rel=1e-10)
    for k in grads["reverse"][1]:
        np.testing.assert_allclose(
            np.asarray(grads["forward"][1][k]), np.asarray(grads["reverse"][1][k]), rtol=1e-7, atol=1e-12
        )


def test_the_tuning_namespace_keeps_the_single_module_names():
    from jaxsmc.tuner import baselines, config, cost, loop, report, robust_es, run

    old = [
        "SCHEMA",
        "HISTORY",
        "TuningError",
        "default_config",
        "validate",
        "base_raw",
        "chatter_estimate",
        "soft_cap",
        "make_cost",
        "normalizers",
        "dual_step",
        "Run",
        "make_optimizer",
        "train",
        "run_baseline",
        "heldout",
        "heldout_markdown",
        "gains_toml",
    ]
    assert set(old) <= set(TU.__all__) and jaxsmc.tuner.tuning is TU and TU.R is R
    for name in TU.__all__:
        homes = [m for m in (baselines, config, cost, loop, report, robust_es, run) if name in vars(m)]
        assert homes and all(getattr(m, name) is getattr(TU, name) for m in homes), name


@pytest.mark.slow
def test_tune_cli_runs_the_cmaes_min_max_and_reports_it(tmp_path):
    from jaxsmc.io import toml_dumps

    tc = tiny(
        robust=ES_MINMAX,
        optim={"steps": 2, "val_every": 1},
        baseline={"method": "none"},
    )
    cfgf = tmp_path / "es.toml"
    cfgf.write_text(toml_dumps(tc.to_dict()))
    out = tmp_path / "run"
    p = _cli("tune", "--config", str(cfgf), "--out", str(out))
    assert p.returncode == 0, p.stderr
    assert set(json.loads((out / "heldout.json").read_text())) == {"paper", "tuned (CMA-ES min-max)"}
    assert "CMA-ES min-max (jaxsmc.tuner.robust_es): 2 generations" in (out / "report.md").read_text()
    rows = (out / "history.csv").read_text().splitlines()
    assert len(rows) == 3 and rows[0].endswith("pool_worst,sigma")
    assert (out / "fig_loss.png").exists() and (out / "gains.toml").exists()
