"""Batch evaluation (jaxsmc.batch.evaluate): sharded = unsharded, chunked = unchunked, CLI."""

import dataclasses
import json
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxsmc
from jaxsmc.batch import evaluate as E
from jaxsmc.batch import families
from jaxsmc.batch import scenarios as S
from jaxsmc.batch import summary as SM
from jaxsmc.sim.metrics import Metrics


def _cfg(T=0.5, surface=None):
    return jaxsmc.build(jaxsmc.load("paper", overrides=[f"sim.T={T}"], surface=surface), np.float64)


def test_two_devices_exist():
    assert len(jax.devices()) >= 2


def _same(a: Metrics, b: Metrics, rtol=1e-9):
    for f in Metrics._fields:
        np.testing.assert_allclose(
            np.asarray(getattr(a, f)), np.asarray(getattr(b, f)), rtol=rtol, atol=1e-12, err_msg=f
        )


def test_sharded_equals_unsharded_and_chunked_equals_unchunked():
    cfg, spec = _cfg(), families.load_spec("mixed")
    _, one = E.evaluate(cfg, spec, n=24, devices=jax.devices()[:1], chunk=24)
    _, two = E.evaluate(cfg, spec, n=24, devices=jax.devices()[:2], chunk=24)
    _, chunked = E.evaluate(cfg, spec, n=24, devices=jax.devices()[:2], chunk=8)
    _, ragged = E.evaluate(cfg, spec, n=24, devices=jax.devices()[:2], chunk=10)  # padded last chunk
    _same(one, two)
    _same(one, chunked)
    _same(one, ragged)
    sc = S.sample(S.split_key(0, "test"), spec, 24)
    _close(
        SM.summarize(one, np.asarray(sc.index), np.asarray(sc.seed)),
        SM.summarize(chunked, np.asarray(sc.index), np.asarray(sc.seed)),
    )


def _close(a, b):
    """Nested summaries equal, floats to 1e-9 relative (chunk sizes change XLA's vector code)."""
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for k in a:
            _close(a[k], b[k])
    elif isinstance(a, list):
        assert len(a) == len(b)
        for x, y in zip(a, b):
            _close(x, y)
    elif isinstance(a, float):
        assert a == pytest.approx(b, rel=1e-9, abs=1e-15)
    else:
        assert a == b


@pytest.mark.parametrize("family", ["mixed", "noise"])
def test_sharded_gradient_equals_plain_gradient_of_the_differentiated_fields(family):
    """make_value_and_grad over 2 devices and 2 tiles = jax.grad of the plain batched rollout, for
    the fields in ``wrt`` only; an unknown field is refused. ``noise`` has a disturbance shared by
    every scenario (replicated, not varying along the mesh axis), which the plant's custom VJP
    must accept."""
    cfg = _cfg(T=0.1)
    sc = S.sample(S.split_key(0, "train"), families.load_spec(family), 8)
    cost = lambda m: jnp.sum(m.ise, 0) + 1e-3 * jnp.sum(m.tv_rate, 0)  # noqa: E731
    vg = E.make_value_and_grad(cfg, sc, jax.devices()[:2], cost, tile=2)
    val, g = vg(cfg, sc)
    assert set(g) == {"gains", "controller_leaves"}  # the default: what a tuning changes

    def ref(gains, own):
        c = dataclasses.replace(cfg, gains=gains, controller_leaves=own)
        return jnp.mean(cost(jaxsmc.rollout(S.apply(c, sc), store=False).metrics))

    v_ref, (g_gains, g_own) = jax.value_and_grad(ref, argnums=(0, 1))(cfg.gains, cfg.controller_leaves)
    # With measurement noise the sharded, tiled run and the plain one differ by 6e-9 relative in
    # value and by up to 2e-4 on the smallest gradient components (1.6e-9 absolute). The forward
    # pass alone differs as much (the evaluator; also the same rollout under jit against eager):
    # the ITSMC surface starts at S(0) = 0, the two compiled programs round the initial memory
    # differently by an ulp (4e-16), S(0) comes out 0 or +-1e-16, and the exact sign(S) of the
    # switching law differs at step 0. So this family is held to a looser tolerance, which still
    # catches a wrong backward pass.
    rv, rg = (1e-10, 1e-7) if family == "mixed" else (1e-7, 1e-4)

    def close(a, b):
        b = np.asarray(b)
        tol = 1e-12 if family == "mixed" else rg * float(np.max(np.abs(b)))
        np.testing.assert_allclose(np.asarray(a), b, rtol=rg, atol=tol)

    np.testing.assert_allclose(float(val), float(v_ref), rtol=rv)
    for a, b in zip(jax.tree.leaves(g["gains"]), jax.tree.leaves(g_gains)):
        close(a, b)
    close(g["controller_leaves"].wn, g_own.wn)
    assert any(np.any(np.asarray(a) != 0) for a in jax.tree.leaves(g["gains"]))
    with pytest.raises(ValueError, match="wrt: not config fields: gain"):
        E.make_value_and_grad(cfg, sc, jax.devices()[:2], cost, wrt=("gain",))


@pytest.mark.slow
def test_checkpointed_gradient_memory_grows_as_the_square_root_of_the_horizon():
    """Four times the horizon: the segment-checkpointed gradient's temporaries grow about twice
    (sqrt 4), those of the gradient without checkpointing about four times."""
    sc = S.sample(S.split_key(0, "train"), families.load_spec("paper"), 8)
    cost = lambda m: jnp.sum(m.ise, 0)  # noqa: E731

    def temp_bytes(T, checkpoint):
        cfg = jaxsmc.build(jaxsmc.load("paper", overrides=[f"sim.T={T}"]), np.float32)
        vg = E.make_value_and_grad(cfg, sc, jax.devices()[:1], cost, checkpoint=checkpoint)
        return vg.lower(cfg, sc).compile().memory_analysis().temp_size_in_bytes

    ck = temp_bytes(1.6, 0) / temp_bytes(0.4, 0)
    full = temp_bytes(1.6, None) / temp_bytes(0.4, None)
    assert ck < 2.6 and full > 3.5, (ck, full)


def test_batched_scenarios_equal_one_by_one_rollouts():
    cfg, spec = _cfg(), families.load_spec("mixed")
    sc, met = E.evaluate(cfg, spec, n=6, devices=jax.devices()[:2], chunk=6)
    f = jax.jit(lambda c, s: jaxsmc.rollout(S.apply(c, s), store=False).metrics)
    for i in (0, 5):
        mi = f(cfg, S.take(sc, slice(i, i + 1)))
        for name in Metrics._fields:
            np.testing.assert_allclose(
                np.asarray(getattr(mi, name))[..., 0],
                np.asarray(getattr(met, name))[..., i],
                rtol=1e-9,
                atol=1e-12,
            )


def test_memory_budget_and_chunk_rules():
    with pytest.raises(jaxsmc.ConfigError, match="too small"):
        E.chunk_size(100, 2, per_scenario=10_000, budget=15_000)
    assert E.chunk_size(100, 2, 1000, 1 << 30) == 100
    assert E.chunk_size(101, 2, 1000, 1 << 30) == 102
    assert E.chunk_size(10_000, 2, 1000, 20_001) == 20
    with pytest.raises(jaxsmc.ConfigError, match="this machine has"):
        E.select_devices(len(jax.devices()) + 1)


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "jaxsmc.cli", *args], capture_output=True, text=True)


def test_cli_evaluate_resume_and_replay(tmp_path):
    out = tmp_path / "ev"
    args = [
        "evaluate",
        "--scenarios",
        "12",
        "--family",
        "mixed",
        "--set",
        "sim.T=0.3",
        "--chunk",
        "4",
        "--replays",
        "1",
        "--out",
        str(out),
    ]
    p = _cli(*args)
    assert p.returncode == 0, p.stderr
    for f in (
        "results.npz",
        "results.csv",
        "summary.json",
        "summary.md",
        "fig_ecdf.png",
        "fig_failures.png",
        "fig_worst_replays.png",
        "manifest.json",
    ):
        assert (out / f).exists(), f
    assert len(list((out / "chunks").glob("chunk_*.npz"))) == 3
    first = json.loads((out / "summary.json").read_text())
    # an interrupted run leaves finished chunks: drop one and run again; the rest are reused
    (out / "chunks" / "chunk_00001.npz").unlink()
    p = _cli(*args)
    assert p.returncode == 0 and "resuming: 2 chunk(s)" in p.stdout, p.stdout + p.stderr
    assert json.loads((out / "summary.json").read_text()) == first
    # a different config in the same directory is refused
    p = _cli(*args[:-2], "--set", "sim.T=0.2", "--out", str(out))
    assert p.returncode == 2 and "another configuration" in p.stderr
    p = _cli("replay", str(out), "--scenario", "3")
    assert p.returncode == 0, p.stderr
    z = np.load(out / "replay_3" / "trajectory.npz")
    assert z["x"].shape == (300, 12)
    rep = json.loads((out / "replay_3" / "metrics.json").read_text())
    res = np.load(out / "results.npz")
    assert rep["errors"]["x"]["rmse"] == pytest.approx(float(res["rmse.x"][3]), rel=1e-4)


@pytest.mark.parametrize(
    "args,needle",
    [
        (["--scenarios", "0"], "--scenarios must be positive"),
        (["--scenarios", "4", "--family", "wind"], "unknown scenario family 'wind'"),
        (["--scenarios", "4", "--devices", "99"], "--devices 99: this machine has"),
        (["--scenarios", "4", "--memory-budget", "10"], "memory budget of 10 bytes is too small"),
    ],
)
def test_cli_evaluate_bad_input(tmp_path, args, needle):
    p = _cli("evaluate", *args, "--out", str(tmp_path / "x"))
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], p.stderr
    assert not (tmp_path / "x").exists()


def test_bad_range_file(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text("[paper]\namplitude = [3.0, 1.0]\n")
    p = _cli("evaluate", "--scenarios", "4", "--family", str(f), "--out", str(tmp_path / "x"))
    assert p.returncode == 2 and "paper.amplitude: min 3 > max 1" in p.stderr


def test_the_worst_scenarios_are_the_earliest_failures_then_the_largest_errors():
    from jaxsmc.workflows.batch_eval import worst_scenarios

    cols = {
        "index": np.array([10, 11, 12, 13]),
        "diverged": np.array([False, True, False, True]),
        "t_div": np.array([np.inf, 7.0, np.inf, 3.0]),
        "rmse.position": np.array([0.5, 9.0, 2.0, 9.0]),
    }
    assert worst_scenarios(cols, 3) == [(13, "fails at 3.00 s"), (11, "fails at 7.00 s"), (12, "RMSE 2 m")]
