"""The tuning loop: the pure step, validation and rollback, the chattering multiplier, runs that
survive non-finite gradients and interruptions."""

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
from tiny_tuning import tiny

from jaxsmc.tuner import loop as L
from jaxsmc.tuner.config import TuningError
from jaxsmc.tuner.run import Run

TERMS = {k: 1.0 for k in L.TERMS}


def _toy_state(tc, lr_scale=1.0):
    opt = L.make_optimizer(tc)
    state = L.init_state(opt, {"a": jnp.ones(3)}, tc.cost.w_chatter)
    return opt, state._replace(opt_state=L.with_lr_scale(state.opt_state, lr_scale))


def scripted(monkeypatch, value):
    """Every run's validation (:meth:`Run.cost_of`) returns ``value()``: a Run is frozen, so the
    method is patched on the class, for this test only."""
    monkeypatch.setattr(Run, "cost_of", lambda self, u, split, n, T: value())


def test_train_step_is_adam_on_the_schedule_and_pure():
    """The warm-up starts the step size at 0, so the first step leaves u; the second is Adam's
    first real one, -lr sign(g) (the gradient is under the clip norm), times lr_scale."""
    tc = tiny()
    g = {"a": jnp.asarray([0.3, -0.2, 0.1])}
    for scale in (1.0, 0.5):
        opt, s0 = _toy_state(tc, scale)
        batch = L.Gradient(0.3, jnp.asarray(2.0), TERMS, g)
        s1, row = L.train_step(s0, batch, opt)
        np.testing.assert_array_equal(np.asarray(s1.u["a"]), np.ones(3))
        s2, row = L.train_step(s1, batch, opt)
        np.testing.assert_allclose(
            np.asarray(s2.u["a"]), 1.0 - scale * tc.optim.lr * np.sign(g["a"]), rtol=1e-6
        )
        assert (s0.step, s1.step, s2.step) == (0, 1, 2)
        np.testing.assert_array_equal(np.asarray(s0.u["a"]), np.ones(3))  # the input is untouched
        assert row["step"] == 2 and row["horizon"] == 0.3 and row["loss"] == 2.0 and row["lr_scale"] == scale
        assert row["grad_norm"] == pytest.approx(float(np.linalg.norm(g["a"])))
        assert row["skipped"] == 0 and row["val_total"] is None and set(row) == set(L.HISTORY) - {"wall_s"}


def test_after_validation_keeps_the_better_or_rolls_back():
    tc = tiny(optim={"rollback": 3.0})
    opt, s = _toy_state(tc)
    s = L.train_step(s, L.Gradient(0.3, jnp.asarray(1.0), TERMS, {"a": jnp.ones(3)}), opt)[0]
    s = L.with_best(
        s._replace(step=np.asarray(0), u={"a": jnp.full(3, 2.0, jnp.float32)}),
        {"failures": 0, "total": 1.0, "chatter": 1.0},
    )
    s = s._replace(step=np.asarray(1), u={"a": jnp.ones(3, jnp.float32)})
    assert jax.tree.leaves(s) and all(isinstance(a, (np.ndarray, jax.Array)) for a in jax.tree.leaves(s))
    row = {"rolled_back": 0}
    good = {"failures": 0, "total": 0.5, "tracking": 0.5, "chatter": 1.0}
    s1, r1 = L.after_validation(s, good, row, tc)
    assert int(s1.best_step) == 1 and L.best_val(s1) == good and r1["val_total"] == 0.5
    np.testing.assert_array_equal(np.asarray(s1.best_u["a"]), np.ones(3))
    assert r1["rolled_back"] == 0 and row == {"rolled_back": 0}
    bad = {"failures": 1, "total": 0.5, "tracking": 0.5, "chatter": 1.0}
    s2, r2 = L.after_validation(s, bad, row, tc)
    assert r2["rolled_back"] == 1 and L.lr_scale(s2.opt_state) == 0.5
    assert int(s2.best_step) == 0 and L.best_val(s2) == L.best_val(s)
    assert s2.u["a"].dtype == jnp.float32 and np.all(np.asarray(s2.u["a"]) == 2.0)
    worse = {"failures": 0, "total": 2.9, "tracking": 2.9, "chatter": 1.0}  # within rollback x best
    s3, r3 = L.after_validation(s, worse, row, tc)
    assert r3["rolled_back"] == 0 and s3.u is s.u


def test_moment_reset():
    opt = L.make_optimizer(tiny())
    u = {"a": jnp.ones(3)}
    st = opt.update({"a": jnp.ones(3)}, opt.init(u), u)[1]
    r = L.reset_moments(st)
    adam = [
        x
        for x in jax.tree.leaves(r, is_leaf=lambda x: isinstance(x, optax.ScaleByAdamState))
        if isinstance(x, optax.ScaleByAdamState)
    ]
    assert adam and all(float(jnp.sum(jnp.abs(x.mu["a"]))) == 0 and int(x.count) == 1 for x in adam)


def test_nonfinite_steps_are_skipped_counted_and_stop_the_run(tmp_path, monkeypatch):
    opt = L.make_optimizer(tiny())
    u = {"a": jnp.ones(3)}
    st = opt.init(u)
    upd, st = opt.update({"a": jnp.array([jnp.nan, 1.0, 1.0])}, st, u)
    assert L.skipped(st) == 1 and np.all(np.asarray(upd["a"]) == 0)
    tc = tiny(optim={"steps": 12, "val_every": 12, "checkpoint_every": 12})
    run = Run(tc, jax.devices()[:1])

    def nan(self, u, step, w_chatter=None):
        return jnp.float32(1.0), TERMS, jax.tree.map(lambda a: a * jnp.nan, u)

    monkeypatch.setattr(Run, "value_and_grad", nan)  # a Run is frozen: its method is patched on the class
    with pytest.raises(TuningError, match="non-finite gradient"):
        L.train(run, tmp_path)


def test_resume_equals_uninterrupted_run(tmp_path):
    tc = tiny()
    a = L.train(Run(tc, jax.devices()[:2]), tmp_path / "a")

    def stop_at_2(row, total):
        if row["step"] == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        L.train(Run(tc, jax.devices()[:2]), tmp_path / "b", progress=stop_at_2)
    b = L.train(Run(tc, jax.devices()[:2]), tmp_path / "b", resume=True)
    for k in a["final_u"]:
        np.testing.assert_array_equal(np.asarray(a["final_u"][k]), np.asarray(b["final_u"][k]))
        np.testing.assert_array_equal(np.asarray(a["u"][k]), np.asarray(b["u"][k]))
    assert [h["loss"] for h in a["history"]] == [h["loss"] for h in b["history"]]


def test_resumed_run_whose_validation_does_not_improve_checkpoints(tmp_path, monkeypatch):
    """The best gains read from a checkpoint are written to the next one as they were read."""
    tc = tiny(optim={"rollback": 0.0})
    vals = iter([1.0, 0.5, 2.0])  # start, step 2 (the best), step 4 (after the resume, worse)

    scripted(monkeypatch, lambda: {"total": next(vals), "tracking": 1.0, "chatter": 1.0, "failures": 0})

    def run():
        return Run(tc, jax.devices()[:1])

    def stop_at_2(row, total):
        if row["step"] == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        L.train(run(), tmp_path, progress=stop_at_2)
    out = L.train(run(), tmp_path, resume=True)
    assert out["step"] == 2 and len(out["history"]) == 4
    assert int(np.load(tmp_path / "checkpoint.npz")["step"]) == 4


def test_failed_validation_rolls_back_to_the_best_gains(tmp_path, monkeypatch):
    """A validation with a diverged scenario restores the best gains and halves the step size."""
    tc = tiny(optim={"steps": 6, "val_every": 2, "rollback": 3.0})
    run = Run(tc, jax.devices()[:2])
    vals = iter([(0, 2.0), (0, 1.0), (1, 0.5), (0, 0.9)])  # (diverged, total) at start, steps 2, 4, 6

    def fake_val():
        failures, total = next(vals)
        return {"total": total, "tracking": total, "chatter": 1.0, "failures": failures}

    scripted(monkeypatch, fake_val)
    out = L.train(run, tmp_path)
    h = {r["step"]: r for r in out["history"]}
    assert h[4]["rolled_back"] == 1 and h[2]["rolled_back"] == h[6]["rolled_back"] == 0
    assert h[4]["lr_scale"] == 1.0 and h[5]["lr_scale"] == 0.5
    assert out["step"] == 6  # fewer failures beats a lower cost
    # the gains after step 4 are the step-2 gains again, and training went on from them
    g = np.load(tmp_path / "gains_history.npz")
    for k in g.files:
        np.testing.assert_array_equal(g[k][3], g[k][1])
    assert any(not np.array_equal(g[k][2], g[k][1]) for k in g.files)  # step 3 had moved them
    assert any(not np.array_equal(g[k][4], g[k][1]) for k in g.files)  # and step 5 moves on
    template = L.init_state(L.make_optimizer(tc), run.u0, tc.cost.w_chatter)
    state, log = L._restore(tmp_path / "checkpoint.npz", template)
    assert L.lr_scale(state.opt_state) == 0.5 and int(state.step) == 6 and len(log.history) == 6


def test_the_starting_gains_are_kept_when_tuning_only_makes_them_worse(tmp_path, monkeypatch):
    tc = tiny(optim={"steps": 4, "val_every": 2, "rollback": 0.0})
    run = Run(tc, jax.devices()[:2])
    vals = iter([(0, 1.0), (0, 2.0), (1, 0.5)])  # start, steps 2 and 4: never better
    scripted(monkeypatch, lambda: dict(zip(("failures", "total"), next(vals)), tracking=1.0, chatter=1.0))
    out = L.train(run, tmp_path)
    assert out["step"] == 0
    for k in out["u"]:
        np.testing.assert_array_equal(np.asarray(out["u"][k]), np.asarray(run.u0[k]))


def test_u_start_sets_the_start_and_fills_untuned_gains_from_the_base(tmp_path, monkeypatch):
    """A start that holds only some of the run's parameters (fine-tuning with one more gain): the
    others start at the base config's values; a start with a parameter the run does not tune is
    refused, since its tuned value would be lost."""
    tc = tiny(optim={"steps": 2, "val_every": 2, "rollback": 0.0})
    run = Run(tc, jax.devices()[:2])
    vals = iter([(0, 1.0), (0, 2.0)])  # the start is never beaten: the result is the start
    scripted(monkeypatch, lambda: dict(zip(("failures", "total"), next(vals)), tracking=1.0, chatter=1.0))
    first, *rest = run.u0
    start = {first: run.u0[first] + 0.25}
    out = L.train(run, tmp_path / "a", u_start=start)
    np.testing.assert_array_equal(np.asarray(out["u"][first]), np.asarray(start[first]))
    for k in rest:
        np.testing.assert_array_equal(np.asarray(out["u"][k]), np.asarray(run.u0[k]))
    with pytest.raises(ValueError, match="u_start: nosuch not among"):
        L.train(run, tmp_path / "b", u_start={**start, "nosuch": jnp.zeros(6)})


def test_chattering_multiplier_follows_validation_and_is_traced(tmp_path, monkeypatch):
    """Validation chattering above the cap raises the weight of the next steps' gradient by
    dual_step, with no recompilation; the checkpoint holds the multiplier."""
    tc = tiny(
        cost={"w_chatter": 0.5, "chatter_cap": 1.0, "dual_rate": 1.0},
        optim={"steps": 4, "val_every": 2, "rollback": 0.0},
    )
    run = Run(tc, jax.devices()[:2])
    scripted(monkeypatch, lambda: {"total": 1.0, "tracking": 1.0, "chatter": 2.0, "failures": 0})
    out = L.train(run, tmp_path)
    w = [r["w_chatter"] for r in out["history"]]
    assert w == pytest.approx([0.5, 0.5, 0.5 * np.e, 0.5 * np.e])
    assert float(np.load(tmp_path / "checkpoint.npz")["w_chatter"]) == pytest.approx(0.5 * np.e**2)
    # the weight enters the loss linearly through the chattering term, and is an argument
    u = out["final_u"]
    l1, t1, _ = run.value_and_grad(u, 0, 0.5)
    jitted = run.cache[("grad", run.horizon(0))].jitted  # the jax.jit inside batch.evaluate.OnMesh
    size = jitted._cache_size()
    l2, _, _ = run.value_and_grad(u, 0, 2.0)
    assert jitted._cache_size() == size
    np.testing.assert_allclose(float(l2) - float(l1), 1.5 * float(t1["chatter"]), rtol=1e-4)


def test_starting_gains_that_diverge_everywhere_stop_with_the_reason(tmp_path):
    """The printed ASTLSMC gains diverge at 0.26 s on every scenario: no scale to normalise by."""
    tc = tiny(base={"surface": "lsmc"}, tune={"params": ["rho", "eps", "tau"], "bounds": {}})
    with pytest.raises(TuningError, match="the starting gains diverge on all 4 reference scenarios"):
        L.train(Run(tc, jax.devices()[:2]), tmp_path)
