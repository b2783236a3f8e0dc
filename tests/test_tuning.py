"""Gain tuning: reparameterisation, surrogate gradients, the optimiser loop, runs that survive."""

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

import jaxsmc
from jaxsmc import reparam as R
from jaxsmc import scenarios as S
from jaxsmc import surrogates
from jaxsmc import tuning as TU
from jaxsmc.config import ConfigError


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


@pytest.mark.parametrize("names,bounds,needle", [
    (["lam9"], {}, "'lam9' is not a tunable gain"),
    (["lam1"], {"lam1": [5.0, 5.0]}, "low 5 must be below high 5"),
    (["gam1"], {"gam1": [0.2, 1.2]}, "exponent must stay in (0, 1)"),
    (["eps"], {"eps": [-1.0, 3.0]}, "gain must stay positive"),
    (["lam1"], {"tau": [1.0, 2.0]}, "'tau' is not among tune.params"),
])
def test_bad_parameter_specs(names, bounds, needle):
    with pytest.raises(ConfigError, match=needle.replace("(", r"\(").replace(")", r"\)")):
        R.make_params(names, bounds)


def test_bad_tuning_config():
    with pytest.raises(ConfigError, match="optim.lr: must be > 0"):
        TU.validate({"optim": {"lr": 0.0}})
    with pytest.raises(ConfigError, match="unknown key optim.'learning_rate'"):
        TU.validate({"optim": {"learning_rate": 0.1}})
    with pytest.raises(ConfigError, match="optim.horizons: steps must start at 0"):
        TU.validate({"optim": {"horizons": [[3, 1.0]]}})
    with pytest.raises(ConfigError, match="cost.chatter_from: 2 s must be below every training horizon"):
        TU.validate({"cost": {"chatter_from": 2.0}, "optim": {"horizons": [[0, 2.0]]}})
    with pytest.raises(ConfigError, match="cost.dual_rate: needs cost.chatter_cap > 0"):
        TU.validate({"cost": {"dual_rate": 1.0}})
    with pytest.raises(ConfigError, match="cost.chatter_cap: must be >= 0"):
        TU.validate({"cost": {"chatter_cap": -1.0}})


@pytest.mark.parametrize("mode", ["ste", "smooth"])
def test_surrogate_gradients_are_finite_at_zero(mode):
    ops = surrogates.make(mode)
    z = jnp.zeros((6,))
    for a in (0.5, 0.8, 0.95):
        g = jax.grad(lambda x: jnp.sum(ops.sig(x, a)))(z)
        ga = jax.grad(lambda aa: jnp.sum(ops.sig(z, aa)))(jnp.full((6,), a))
        assert np.all(np.isfinite(g)) and np.all(g > 0) and np.all(np.isfinite(ga))
    g = jax.grad(lambda x: jnp.sum(ops.sign(x)))(z)
    np.testing.assert_allclose(np.asarray(g), 1.0 / np.asarray(surrogates.DEFAULT_PHI), rtol=1e-6)
    # exact mode: subgradient 0, still finite
    assert np.all(np.isfinite(jax.grad(lambda x: jnp.sum(surrogates.EXACT.sig(x, 0.5)))(z)))


@pytest.mark.parametrize("mode", ["exact", "ste", "smooth"])
def test_controller_gradient_at_equilibrium_is_finite(mode):
    """At hover with e = ė = S = 0 the gradient of U with respect to every gain is finite."""
    raw = jaxsmc.config.apply_overrides(jaxsmc.load("paper"), {
        "reference.kind": "hover", "reference.target": [0, 0, 1.0], "disturbance.amplitude": 0.0,
        "sim.x0": [0, 0, 0, 0, 1.0, 0, 0, 0, 0, 0, 0, 0]})
    cfg = dataclasses.replace(jaxsmc.build(jaxsmc.config.validate(raw), np.float64),
                              ops=surrogates.make(mode))
    ctrl = jaxsmc.Cascade("itsmc", ops=cfg.ops)

    def U(gains):
        p = dataclasses.replace(cfg.controller_params(), gains=gains)
        cs = ctrl.init(cfg.x0, 0.0, cfg.reference, p)
        _, cs, _ = ctrl.step(cs, cfg.x0, 0.0, cfg.reference, p, 1e-3)
        return jnp.sum(ctrl.step(cs, cfg.x0, 1e-3, cfg.reference, p, 1e-3)[0] ** 2)

    g = jax.grad(U)(cfg.gains)
    assert all(bool(jnp.all(jnp.isfinite(a))) for a in jax.tree.leaves(g))


def _tiny(**over):
    tc = TU.default_config()
    tc["optim"].update(steps=4, val_every=2, checkpoint_every=2, horizons=[[0, 0.3]], warmup=1)
    tc["scenarios"].update(batch=4, val=4, test=4)
    tc["eval"]["T"] = 0.5
    tc["cost"]["chatter_from"] = 0.05   # below the tiny horizons (the estimate stays exercised)
    tc["baseline"]["pairs"] = 1
    for sec, d in over.items():
        tc[sec].update(d)
    return TU.validate(tc)


def test_smooth_gradient_matches_central_differences():
    """float64, short horizon, smooth surrogate: AD gradient in u equals central differences."""
    jax.config.update("jax_enable_x64", True)
    tc = _tiny(optim={"surrogate": "smooth", "horizons": [[0, 0.2]]})
    run = TU.Run(tc, jax.devices()[:1])
    T = 0.2
    base = dataclasses.replace(run.cfg(T), ops=run.ops)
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
    fd = np.array([(loss(unravel(flat.at[i].add(h))) - loss(unravel(flat.at[i].add(-h)))) / (2 * h)
                   for i in range(flat.size)])
    scale = np.max(np.abs(gflat))
    big = np.abs(fd) > 1e-6 * scale
    assert big.sum() >= 24  # most parameters matter over 0.2 s
    np.testing.assert_allclose(gflat[big], fd[big], rtol=1e-4)
    np.testing.assert_allclose(gflat[~big], fd[~big], atol=1e-6 * scale)


@pytest.mark.parametrize("family", [f if f == "mixed" else pytest.param(f, marks=pytest.mark.slow)
                                    for f in ["mixed", *S.FAMILIES]])
def test_surrogate_gradients_finite_for_every_family(family):
    tc = _tiny(scenarios={"family": family})
    run = TU.Run(tc, jax.devices()[:2])
    loss, terms, g = run.value_and_grad(run.u0, 0)
    assert np.isfinite(float(loss))
    assert all(bool(jnp.all(jnp.isfinite(a))) for a in jax.tree.leaves(g))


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
            return (x + dt * xd, xd + dt * (u + d), v - dt * k2 * ops.sign(S_[None])[0],
                    J + dt * x * x + 1e-4 * jnp.abs(u - up), u), None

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


def test_nonfinite_steps_are_skipped_counted_and_stop_the_run(tmp_path):
    opt = TU.make_optimizer(_tiny())
    u = {"a": jnp.ones(3)}
    st = opt.init(u)
    upd, st = opt.update({"a": jnp.array([jnp.nan, 1.0, 1.0])}, st, u)
    assert int(st.total_notfinite) == 1 and np.all(np.asarray(upd["a"]) == 0)
    tc = _tiny(optim={"steps": 12, "val_every": 12, "checkpoint_every": 12})
    run = TU.Run(tc, jax.devices()[:1])
    nan = lambda u, step, w_chatter=None: (jnp.float32(1.0), {k: 1.0 for k in ("tracking", "position", "attitude",  # noqa: E731
                                                              "chatter", "effort", "adapt", "safety")},
                           jax.tree.map(lambda a: a * jnp.nan, u))
    run.value_and_grad = nan
    with pytest.raises(TU.TuningError, match="non-finite gradient"):
        TU.train(run, tmp_path)


def test_resume_equals_uninterrupted_run(tmp_path):
    tc = _tiny()
    a = TU.train(TU.Run(tc, jax.devices()[:2]), tmp_path / "a")

    def stop_at_2(row, total):
        if row["step"] == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        TU.train(TU.Run(tc, jax.devices()[:2]), tmp_path / "b", progress=stop_at_2)
    b = TU.train(TU.Run(tc, jax.devices()[:2]), tmp_path / "b", resume=True)
    for k in a["final_u"]:
        np.testing.assert_array_equal(np.asarray(a["final_u"][k]), np.asarray(b["final_u"][k]))
        np.testing.assert_array_equal(np.asarray(a["u"][k]), np.asarray(b["u"][k]))
    assert [h["loss"] for h in a["history"]] == [h["loss"] for h in b["history"]]


def test_failed_validation_rolls_back_to_the_best_gains(tmp_path):
    """A validation with a diverged scenario restores the best gains and halves the step size."""
    tc = _tiny(optim={"steps": 6, "val_every": 2, "rollback": 3.0})
    run = TU.Run(tc, jax.devices()[:2])
    scripted = iter([(0, 2.0), (0, 1.0), (1, 0.5), (0, 0.9)])   # (diverged, total) at start, steps 2, 4, 6

    def fake_val(u, split, n, T):
        failures, total = next(scripted)
        return {"total": total, "tracking": total, "chatter": 1.0, "failures": failures}

    run.cost_of = fake_val
    out = TU.train(run, tmp_path)
    h = {r["step"]: r for r in out["history"]}
    assert h[4]["rolled_back"] == 1 and h[2]["rolled_back"] == h[6]["rolled_back"] == 0
    assert h[4]["lr_scale"] == 1.0 and h[5]["lr_scale"] == 0.5
    assert out["step"] == 6                      # fewer failures beats a lower cost
    # the gains after step 4 are the step-2 gains again, and training went on from them
    g = np.load(tmp_path / "gains_history.npz")
    for k in g.files:
        np.testing.assert_array_equal(g[k][3], g[k][1])
    assert any(not np.array_equal(g[k][2], g[k][1]) for k in g.files)   # step 3 had moved them
    assert any(not np.array_equal(g[k][4], g[k][1]) for k in g.files)   # and step 5 moves on
    ck = np.load(tmp_path / "checkpoint.npz")
    assert float(ck["lr_scale"]) == 0.5


def test_the_starting_gains_are_kept_when_tuning_only_makes_them_worse(tmp_path):
    tc = _tiny(optim={"steps": 4, "val_every": 2, "rollback": 0.0})
    run = TU.Run(tc, jax.devices()[:2])
    scripted = iter([(0, 1.0), (0, 2.0), (1, 0.5)])   # start, steps 2 and 4: never better
    run.cost_of = lambda u, split, n, T: dict(zip(("failures", "total"), next(scripted)),
                                              tracking=1.0, chatter=1.0)
    out = TU.train(run, tmp_path)
    assert out["step"] == 0
    for k in out["u"]:
        np.testing.assert_array_equal(np.asarray(out["u"][k]), np.asarray(run.u0[k]))


def test_soft_cap_known_answers():
    t = jnp.asarray([0.0, 1.0, 10.0, 10.0 * np.e, 1e4])
    np.testing.assert_allclose(np.asarray(TU.soft_cap(t, 10.0)),
                               [0.0, 1.0, 10.0, 20.0, 10.0 * (1 + np.log(1e3))], rtol=1e-12)
    slope = jax.vmap(jax.grad(lambda x: TU.soft_cap(x, 10.0)))(jnp.asarray([9.999, 10.001, 100.0]))
    np.testing.assert_allclose(np.asarray(slope), [1.0, 1 / 1.0001, 0.1], rtol=1e-6)
    np.testing.assert_array_equal(np.asarray(TU.soft_cap(t, 0.0)), np.asarray(t))
    with pytest.raises(ConfigError, match="cost.term_cap: 0 .off. or at least 1"):
        TU.validate({"cost": {"term_cap": 0.5}})


def test_validation_order_and_moment_reset():
    assert TU._better({"failures": 0, "total": 5.0}, {"failures": 1, "total": 1.0})
    assert not TU._better({"failures": 0, "total": 2.0}, {"failures": 0, "total": 1.0})
    # with a chattering cap: feasible first, then the smaller excess, then the cost
    feas, over, far = ({"failures": 0, "total": t, "chatter": c} for t, c in ((3.0, 0.9), (1.0, 1.1), (0.5, 1.5)))
    assert TU._better(feas, over, cap=1.0) and not TU._better(over, feas, cap=1.0)
    assert TU._better(over, far, cap=1.0)
    assert TU._better(over, feas, cap=0.0)   # no cap: the cost alone
    opt = TU.make_optimizer(_tiny())
    u = {"a": jnp.ones(3)}
    st = opt.update({"a": jnp.ones(3)}, opt.init(u), u)[1]
    r = TU._reset_moments(st)
    adam = [x for x in jax.tree.leaves(r, is_leaf=lambda x: isinstance(x, optax.ScaleByAdamState))
            if isinstance(x, optax.ScaleByAdamState)]
    assert adam and all(float(jnp.sum(jnp.abs(x.mu["a"]))) == 0 and int(x.count) == 1 for x in adam)


def test_dual_step_known_answer():
    tc = _tiny(cost={"w_chatter": 0.5, "chatter_cap": 1.0, "dual_rate": 2.0})
    assert TU.dual_step(0.5, 1.25, tc) == pytest.approx(0.5 * np.exp(0.5))
    assert TU.dual_step(0.5, 0.75, tc) == pytest.approx(0.5 * np.exp(-0.5))
    assert TU.dual_step(0.5, 1e3, tc) == pytest.approx(50.0)        # at most 100 x w_chatter
    assert TU.dual_step(0.5, float("nan"), tc) == pytest.approx(50.0)
    assert TU.dual_step(0.5, 1.25, _tiny()) == 0.5                  # dual_rate 0: fixed weight


def test_chattering_multiplier_follows_validation_and_is_traced(tmp_path):
    """Validation chattering above the cap raises the weight of the next steps' gradient by
    dual_step, with no recompilation; the checkpoint holds the multiplier."""
    tc = _tiny(cost={"w_chatter": 0.5, "chatter_cap": 1.0, "dual_rate": 1.0},
               optim={"steps": 4, "val_every": 2, "rollback": 0.0})
    run = TU.Run(tc, jax.devices()[:2])
    run.cost_of = lambda u, split, n, T: {"total": 1.0, "tracking": 1.0, "chatter": 2.0, "failures": 0}
    out = TU.train(run, tmp_path)
    w = [r["w_chatter"] for r in out["history"]]
    assert w == pytest.approx([0.5, 0.5, 0.5 * np.e, 0.5 * np.e])
    assert float(np.load(tmp_path / "checkpoint.npz")["w_chatter"]) == pytest.approx(0.5 * np.e ** 2)
    # the weight enters the loss linearly through the chattering term, and is an argument
    u = out["final_u"]
    l1, t1, _ = run.value_and_grad(u, 0, 0.5)
    size = run._grads[run.horizon(0)]._cache_size()
    l2, _, _ = run.value_and_grad(u, 0, 2.0)
    assert run._grads[run.horizon(0)]._cache_size() == size
    np.testing.assert_allclose(float(l2) - float(l1), 1.5 * float(t1["chatter"]), rtol=1e-4)


def test_starting_gains_that_diverge_everywhere_stop_with_the_reason(tmp_path):
    """The printed ASTLSMC gains diverge at 0.26 s on every scenario: no scale to normalise by."""
    tc = _tiny(base={"surface": "lsmc"}, tune={"params": ["rho", "eps", "tau"], "bounds": {}})
    with pytest.raises(TU.TuningError, match="the starting gains diverge on all 4 reference scenarios"):
        TU.train(TU.Run(tc, jax.devices()[:2]), tmp_path)


SCRIPTS = ["tune_default.py", "fair_comparison.py", "pareto_chattering.py"]


@pytest.mark.slow
@pytest.mark.parametrize("script", SCRIPTS)
def test_tuning_scripts_run_at_smoke_size(script, tmp_path):
    here = Path(__file__).parents[1] / "tuning"
    p = subprocess.run([sys.executable, str(here / script), "--quick"], cwd=tmp_path,
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr[-3000:]
    if script == "fair_comparison.py":
        rows = json.loads((tmp_path / "runs/fair_comparison/fair_comparison.json").read_text())
        assert set(rows) == {"itsmc", "lsmc", "tsmc"}
        assert all("tuned (gradient)" in r for r in rows.values())   # every surface tuned
        assert "start gains" in rows["lsmc"]                         # from tuning/lsmc_start.toml
        assert (tmp_path / "runs/fair_comparison/compare_tuned/table.md").exists()
    if script == "pareto_chattering.py":
        assert (tmp_path / "runs/pareto_chattering/pareto.png").exists()


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "jaxsmc.cli", *args], capture_output=True, text=True)


def test_tune_cli_end_to_end_and_gains_load_everywhere(tmp_path):
    from jaxsmc.io import toml_dumps

    cfgf = tmp_path / "tiny.toml"
    cfgf.write_text(toml_dumps(_tiny()))
    out = tmp_path / "run"
    p = _cli("tune", "--config", str(cfgf), "--out", str(out))
    assert p.returncode == 0, p.stderr
    for f in ("config.toml", "history.csv", "checkpoint.npz", "gains.toml", "gains_es.toml",
              "heldout.json", "report.md", "fig_loss.png", "fig_gains.png"):
        assert (out / f).exists(), f
    table = json.loads((out / "heldout.json").read_text())
    assert set(table) == {"paper", "tuned (gradient)", "ES baseline"}
    for k in ("tracking", "tracking_ise", "tracking_itae"):
        assert table["paper"][k]["mean"] == pytest.approx(1.0, rel=1e-5), k
    kind = _tiny()["cost"]["tracking"]
    for row in table.values():   # the cost's measure is one of the two reported
        assert row["tracking"] == pytest.approx(row[f"tracking_{kind}"], rel=1e-6)
    g = str(out / "gains.toml")
    for cmd in (["simulate", "--no-figures"], ["compare"], ["evaluate", "--scenarios", "4", "--replays", "0"]):
        p = _cli(*cmd, "--gains", g, "--set", "sim.T=0.2", "--out", str(tmp_path / cmd[0]))
        assert p.returncode == 0, (cmd, p.stderr)
    # resume with another config is refused; an existing run is not overwritten
    other = tmp_path / "other.toml"
    other.write_text(toml_dumps(_tiny(optim={"lr": 0.01})))
    p = _cli("tune", "--config", str(other), "--resume", str(out))
    assert p.returncode == 2 and "another config" in p.stderr
    p = _cli("tune", "--config", str(cfgf), "--out", str(out))
    assert p.returncode == 2 and "--resume" in p.stderr


def test_tuning_folder_default_is_the_packaged_default():
    import tomllib

    here = Path(__file__).parents[1] / "tuning" / "default.toml"
    assert TU.validate(tomllib.loads(here.read_text())) == TU.default_config()


def test_forward_mode_gradient_equals_reverse_mode():
    jax.config.update("jax_enable_x64", True)
    grads = {}
    for mode in ("reverse", "forward"):
        tc = _tiny(optim={"surrogate": "smooth", "horizons": [[0, 0.1]], "gradient": mode},
                   tune={"params": ["lam1", "tau"]})
        run = TU.Run(tc, jax.devices()[:1])
        loss, _, g = run.value_and_grad(run.u0, 0)
        grads[mode] = (float(loss), g)
    assert grads["reverse"][0] == pytest.approx(grads["forward"][0], rel=1e-10)
    for k in grads["reverse"][1]:
        np.testing.assert_allclose(np.asarray(grads["forward"][1][k]), np.asarray(grads["reverse"][1][k]),
                                   rtol=1e-7, atol=1e-12)


def test_tune_shares_the_common_options(tmp_path):
    from jaxsmc.cli import build_parser, tune_config

    g = tmp_path / "g.toml"
    g.write_text("[gains]\nlam1 = [100, 90, 80, 80, 80, 90]\n")
    args = build_parser().parse_args(["tune", "--surface", "tsmc", "--set", "sim.dt=0.002",
                                      "--gains", str(g), "--preset", "paper"])
    args.preset_given = True
    tc = tune_config(args)
    assert tc["base"]["surface"] == "tsmc" and tc["base"]["set"] == ["sim.dt=0.002"]
    raw = TU.base_raw(tc, 1.0)
    assert raw["sim"]["dt"] == 0.002 and raw["gains"]["lam1"][0] == 100
    p = _cli("tune", "--resume", str(tmp_path), "--surface", "lsmc")
    assert p.returncode == 2 and "--resume takes every setting" in p.stderr
