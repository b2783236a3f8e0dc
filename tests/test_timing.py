"""Sampled-data timing of the rollout (jaxsmc.sim.rollout): a controller period that is a multiple
of the plant step (the plant sub-stepped with the command held), a measurement delay of whole
samples, the tilt bound, and the actuator's saturation share in the metrics."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxsmc
from jaxsmc.dynamics import quadrotor as Q
from jaxsmc.sim.integrators import rk4


def _cfg(*over, preset="paper"):
    return jaxsmc.build(jaxsmc.load(preset, overrides=["sim.T=0.2", *over]), np.float64)


def test_plant_step_equal_to_the_period_is_the_paper_loop():
    a = jaxsmc.simulate(_cfg()).traj
    b = jaxsmc.simulate(_cfg("sim.plant_dt=0.001")).traj
    np.testing.assert_array_equal(np.asarray(a.x), np.asarray(b.x))
    np.testing.assert_array_equal(np.asarray(a.U), np.asarray(b.U))


def test_substeps_hold_the_command_over_the_controller_period():
    """dt = 2 ms, plant_dt = 0.5 ms: each logged sample's next state is four RK4 steps of eq. (1)
    with that sample's U held and the disturbance at the sub-steps' times."""
    cfg = _cfg("sim.dt=0.002", "sim.plant_dt=0.0005")
    assert (cfg.sim.substeps, cfg.sim.n_steps) == (4, 100)
    tr = jaxsmc.simulate(cfg).traj
    x, U, t = (np.asarray(v) for v in (tr.x, tr.U, tr.t))
    for k in (0, 37, 98):
        xk = jnp.asarray(x[k])
        for j in range(4):
            tj = t[k] + j * 0.0005
            Uk = jnp.asarray(U[k])
            xk = rk4(lambda s, xx, Uk=Uk: Q.dynamics(xx, Uk, cfg.disturbance(s), cfg.plant), tj, xk, 0.0005)
        np.testing.assert_allclose(np.asarray(xk), x[k + 1], rtol=1e-12, atol=1e-12)


def test_controller_period_must_be_a_multiple_of_the_plant_step():
    with pytest.raises(jaxsmc.ConfigError, match=r"sim\.dt.*whole multiple of the plant step"):
        jaxsmc.load("paper", overrides=["sim.dt=0.002", "sim.plant_dt=0.0007"])
    with pytest.raises(jaxsmc.ConfigError, match=r"sim\.delay"):
        jaxsmc.load("paper", overrides=["sim.delay=-1"])
    with pytest.raises(jaxsmc.ConfigError, match=r"sim\.delay"):
        jaxsmc.load("paper", overrides=["sim.delay=1.5"])


def test_a_delayed_controller_sees_the_state_of_k_samples_ago():
    """delay = 3: the command at sample k is the controller's step on its memory at k with the
    state of sample k - 3 (the initial state before that); the logged errors stay the true ones."""
    cfg = _cfg("sim.delay=3")
    tr = jaxsmc.simulate(cfg).traj
    ctrl, params = cfg.controller, cfg.controller.params(cfg)
    x = np.asarray(tr.x)
    for k in (1, 2, 3, 10, 150):
        cs = jax.tree.map(lambda a, k=k: a[k], tr.ctrl)
        seen = jnp.asarray(x[max(k - 3, 0)])
        u = ctrl.step(cs, seen, jnp.asarray(tr.t[k]), cfg.reference, params, cfg.sim.dt, cfg.ops).u
        np.testing.assert_allclose(np.asarray(u), np.asarray(tr.U[k]), rtol=1e-12, atol=1e-12)
    r = np.asarray([np.asarray(jaxsmc.control.references.at(cfg.reference, jnp.asarray(t))[0]) for t in tr.t])
    np.testing.assert_allclose(np.asarray(tr.e)[:, :3], x[:, [0, 2, 4]] - r[:, :3], atol=1e-12)
    undelayed = jaxsmc.simulate(_cfg()).traj
    np.testing.assert_array_equal(np.asarray(undelayed.U[0]), np.asarray(tr.U[0]))
    assert not np.allclose(np.asarray(undelayed.U[5]), np.asarray(tr.U[5]))


def test_a_tumble_counts_as_divergence_with_its_time():
    """The paper's laws and gains (no limits, no anti-windup) tumble the Crazyflie: past
    termination.tilt_bound = 90 deg the rollout is flagged with the time, and the stored angles before it
    are within the bound; without the bound nothing is flagged."""
    raw = jaxsmc.load(
        "crazyflie",
        overrides=[
            "sim.T=4",
            "controller.anti_windup=off",
            "controller.limits=false",
            "controller.switching=adaptive_st",
            "controller.tilt_yaw=reference",
        ],
        gains_file="tuning/gains/paper.toml",
    )
    res = jaxsmc.simulate(jaxsmc.build(raw, np.float64))
    m, tr = res.metrics, res.traj
    assert bool(m.diverged) and 1.0 < float(m.t_div) < 4.0
    valid = np.asarray(tr.valid)
    assert np.degrees(np.abs(np.asarray(tr.x)[valid][:, [6, 8]])).max() <= 90.0
    off = jaxsmc.simulate(
        jaxsmc.build({**raw, "termination": {**raw["termination"], "tilt_bound": 0.0}}, np.float64)
    )
    assert not bool(off.metrics.diverged)


def test_saturation_share_is_the_share_of_flagged_samples():
    raw = jaxsmc.load("paper-rotors", overrides=["sim.T=1"], gains_file="tuning/gains/paper.toml")
    res = jaxsmc.simulate(jaxsmc.build(raw, np.float64))
    flags = np.asarray(res.traj.actuator["saturated"])[np.asarray(res.traj.valid)]
    assert float(res.metrics.sat_share[0]) == pytest.approx(flags.mean(), abs=1e-12)
    assert 0.0 < flags.mean() < 1.0
    assert float(jaxsmc.simulate(_cfg()).metrics.sat_share[0]) == 0.0
