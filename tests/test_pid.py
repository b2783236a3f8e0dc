"""The cascaded PID (controller kind ``pid``): known answers of the law, batching, the config
schema of its gains, tracking of the paper's helix, gradients, the command line."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxsmc
from jaxsmc.batch import families
from jaxsmc.batch import scenarios as S
from jaxsmc.control.pid import GAINS, CascadedPID
from jaxsmc.sim.config import ConfigError, load, validate
from jaxsmc.sim.files import read_preset
from jaxsmc.sim.metrics import Metrics

HOVER = [
    "reference.kind=hover",
    "reference.target=[0.3,-0.2,1.5]",
    "reference.psi=0.4",
    "sim.x0=[0.3,0,-0.2,0,1.5,0,0,0,0,0,0.4,0]",
    "disturbance.amplitude=0",
]


def _cfg(overrides=(), preset="pid"):
    return jaxsmc.build(load(preset, overrides=list(overrides)), np.float64)


def test_hover_is_held_exactly():
    """At rest at the hover target, on the target's yaw and without disturbance, every error is
    zero: the command is exactly (m g, 0, 0, 0) (float64), and the plant then stays exactly
    where it is (fl(fl(m g)/m) = g for the paper's m and g) over the whole rollout."""
    cfg = _cfg(HOVER + ["sim.T=2"])
    ctrl = cfg.controller
    params = ctrl.params(cfg)
    cs = ctrl.init(cfg.x0, 0.0, cfg.reference, params)
    U, nxt, sig, _ = ctrl.step(cs, cfg.x0, 0.0, cfg.reference, params, cfg.sim.dt)
    mg = float(cfg.plant.m * cfg.plant.g)
    np.testing.assert_array_equal(np.asarray(U), [mg, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(np.asarray(sig["e"]), np.zeros(6))
    for a in jax.tree.leaves(nxt):
        np.testing.assert_array_equal(np.asarray(a), 0.0)
    res = jaxsmc.simulate(cfg)
    assert not bool(res.metrics.diverged)
    x = np.asarray(res.traj.x)
    np.testing.assert_array_equal(x, np.broadcast_to(np.asarray(cfg.x0), x.shape))
    np.testing.assert_array_equal(np.asarray(res.traj.U), np.broadcast_to(np.asarray(U), (len(x), 4)))


_REPORTED = [f for f in Metrics._fields if f != "zeta1_end"]  # what the PID reports


def test_batched_equals_one_by_one():
    """A batch of mixed scenarios (model mismatch, initial offsets, noise, gusts, ...) in one
    rollout gives each scenario's metrics of its own rollout; jax.vmap over the gains too."""
    cfg = _cfg(["sim.T=0.5"])
    sc = S.sample(S.split_key(0, "test"), families.load_spec("mixed"), 4)
    f = jax.jit(lambda c, s: jaxsmc.rollout(S.apply(c, s), store=False).metrics)
    batched = f(cfg, sc)
    assert not np.any(np.asarray(batched.diverged))
    for i in range(sc.n):
        one = f(cfg, S.take(sc, slice(i, i + 1)))
        assert batched.zeta1_end is None and one.zeta1_end is None  # no adaptive gains
        for name in _REPORTED:
            np.testing.assert_allclose(
                np.asarray(getattr(batched, name))[..., i],
                np.asarray(getattr(one, name))[..., 0],
                rtol=1e-9,
                atol=1e-12,
                err_msg=name,
            )
    scales = jnp.array([0.8, 1.0, 1.3])

    def run(s):
        c = dataclasses.replace(cfg, gains=cfg.gains.replace(kp=cfg.gains.kp * s))
        return jaxsmc.rollout(c, store=False).metrics

    mv = jax.jit(jax.vmap(run))(scales)
    for i, s in enumerate(scales):
        mi = jax.jit(run)(s)
        for name in _REPORTED:
            np.testing.assert_allclose(
                np.asarray(getattr(mv, name))[i],
                np.asarray(getattr(mi, name)),
                rtol=1e-10,
                atol=1e-12,
                err_msg=name,
            )


def test_config_of_the_pid():
    """The preset and the paper preset switched to the PID both validate, to the same config: the
    preset copies the paper's sections and its [gains] are the GainSpec defaults. A wrong length,
    an unknown gain and an out-of-range value name the field."""
    pid = load("pid")
    switched = load("paper", overrides=["controller.kind=pid"])
    assert (
        pid["controller"]
        == switched["controller"]
        == {
            "kind": "pid",
            "limits": False,
            "tilt_max": 35.0,
            "tilt_yaw": "reference",
        }
    )
    assert pid == switched
    assert pid["gains"] == {k: g.default for k, g in GAINS.items()}
    paper = load("paper")
    for section in ("plant", "sim", "reference", "disturbance", "metrics"):
        assert pid[section] == paper[section], section
    assert isinstance(jaxsmc.build(pid).controller, CascadedPID)
    assert set(GAINS) == {"kp", "kv", "ki", "kd", "wd", "i_max"}
    for name, g in GAINS.items():
        lo, hi = g.bounds
        assert all(lo < v < hi for v in g.default), name  # a tuner can start from the defaults
        assert g.doc and not g.exponent
    with pytest.raises(ConfigError, match=r"gains\.kp: expected 6 values, got 3"):
        load("pid", overrides=["gains.kp=[1,2,3]"])
    with pytest.raises(ConfigError, match=r"gains\.kv: expected 6 values, got 7"):
        load("paper", overrides=["controller.kind=pid", "gains.kv=[1,2,3,4,5,6,7]"])
    with pytest.raises(ConfigError, match=r"unknown key 'gains.lam1'"):
        load("pid", overrides=["gains.lam1=1"])
    raw = read_preset("pid")
    raw["gains"]["lam1"] = [1.0] * 6
    with pytest.raises(ConfigError, match=r"unknown key gains\.'lam1'"):
        validate(raw)
    with pytest.raises(ConfigError, match=r"gains\.i_max\[3\]: 0 is out of range"):
        load("pid", overrides=["gains.i_max=[5,5,5,0,10,10]"])
    with pytest.raises(ConfigError, match=r"unknown key 'controller.surface'"):
        load("pid", overrides=["controller.surface=itsmc"])


def test_tracks_the_paper_helix():
    """20 s of the paper's helix from the paper's initial state (1 m off in y, 1 rad in roll and
    pitch), with the paper's disturbance: no divergence, every channel within tol = 0.02 of its
    reference after 2 s, and over the last 10 s the position errors stay below 1 cm (measured:
    max |e| 7.2, 7.5, 3.0 mm on x, y, z over t >= 10 s; RMSE over the run 6.0, 91.5, 3.6 mm,
    the y one the initial 1 m offset)."""
    res = jaxsmc.simulate(_cfg())
    m = res.metrics
    assert not bool(m.diverged)
    assert np.all(np.asarray(res.traj.valid))
    assert np.all(np.asarray(m.converged))
    assert np.all(np.asarray(m.conv_time) < 2.0), np.asarray(m.conv_time)
    t, e = np.asarray(res.traj.t), np.asarray(res.traj.e)
    late = np.abs(e[t >= 10.0]).max(axis=0)
    assert np.all(late[:3] < 0.01), late
    assert np.all(late[3:] < 0.02), late
    rmse = np.asarray(m.rmse)
    assert np.all(rmse[[0, 2]] < 0.01) and rmse[1] < 0.1, rmse
    assert m.zeta1_end is None  # no adaptive gains, so no such metric


def test_gradient_of_the_ise_wrt_kp_equals_finite_differences():
    """Reverse-mode gradient of the ISE with respect to the six outer P gains = central finite
    differences (float64, 0.3 s). The attitude integrals sit on their clamp during the start-up;
    the loop is smooth apart from it, so the two agree to 1e-9 relative (measured) but for the
    yaw gain, whose derivative is 7e-9 and rounding-limited."""
    base = _cfg(["sim.T=0.3"])

    @jax.jit
    def cost(kp):
        c = dataclasses.replace(base, gains=base.gains.replace(kp=kp))
        return jnp.sum(jaxsmc.rollout(c, store=False).metrics.ise)

    k0 = base.gains.kp
    g = np.asarray(jax.jit(jax.grad(cost))(k0))
    fd = np.empty(6)
    for i in range(6):
        h = 1e-5 * float(k0[i])
        d = jnp.zeros(6).at[i].set(h)
        fd[i] = (float(cost(k0 + d)) - float(cost(k0 - d))) / (2 * h)
    assert np.all(np.isfinite(g)) and np.all(g[:5] != 0)
    np.testing.assert_allclose(g[:5], fd[:5], rtol=1e-6)
    np.testing.assert_allclose(g[5], fd[5], rtol=1e-3, atol=1e-11)


def test_cli_simulates_the_pid_preset_with_its_figures(tmp_path):
    from jaxsmc.cli import main

    out = tmp_path / "run"
    assert main(["simulate", "--preset", "pid", "--set", "sim.T=0.5", "--out", str(out)]) == 0
    z = np.load(out / "trajectory.npz")
    assert set(z.files) == {"t", "x", "U", "e", "valid", "r"}  # no S, no zeta1: the PID has none
    assert (out / "metrics.json").exists() and (out / "fig_g_inputs.png").exists()
    assert not (out / "fig_e_gains_position.png").exists()


def test_jaxsmc_tune_tunes_the_pid_gains_by_their_own_names(tmp_path):
    """``jaxsmc tune`` on the pid preset (a tiny budget): the tuned parameters are the PID's own
    gains, and gains.toml holds them."""
    import tomllib

    from tiny_tuning import tiny

    from jaxsmc.cli import main
    from jaxsmc.io import toml_dumps

    tc = tiny(
        base={"preset": "pid", "surface": ""},
        tune={"params": ["kp", "kv"], "bounds": {}},
        baseline={"method": "none"},
    )
    cfg = tmp_path / "tune.toml"
    cfg.write_text(toml_dumps(tc.to_dict()))
    assert main(["tune", "--config", str(cfg), "--out", str(tmp_path / "run")]) == 0
    gains = tomllib.loads((tmp_path / "run" / "gains.toml").read_text())["gains"]
    start = jaxsmc.load("pid")["gains"]
    assert set(gains) == set(start)  # the PID's gains, none of the SMC's
    assert gains["kp"] != start["kp"] and gains["kv"] != start["kv"]  # tuned
    assert all(gains[k] == start[k] for k in start if k not in ("kp", "kv"))
