"""The rotor actuator (jaxsmc.dynamics.rotors, actuators.Rotors) and the airframe presets: hover is an
exact equilibrium, the allocation inverts the mixer, every desaturation keeps the rotors in their
limits with its documented priorities, the motor lag has its time constant, Omega_r enters eq. (1)
as written, and bad airframes are refused with the field named."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxsmc
from jaxsmc.control.surrogates import make
from jaxsmc.dynamics import quadrotor as Q
from jaxsmc.dynamics import rotors as R
from jaxsmc.dynamics.actuators import Rotors
from jaxsmc.sim.config import ConfigError

AIRFRAMES = ("paper-rotors", "crazyflie", "quad1kg")


def _cfg(preset, *over):
    return jaxsmc.build(jaxsmc.load(preset, overrides=list(over)), np.float64)


@pytest.mark.parametrize("preset", AIRFRAMES)
def test_hover_is_an_exact_equilibrium(preset):
    """U = (m g, 0, 0, 0): four equal thrusts m g / 4 and speeds, the wrench back exactly, Omega_r = 0
    and a state at rest that does not move (float64)."""
    cfg = _cfg(preset)
    p, act = cfg.actuator_params, cfg.actuator
    mg = float(cfg.plant.m * cfg.plant.g)
    U = jnp.asarray([mg, 0.0, 0.0, 0.0], jnp.float64)
    w = act.init(U, p)
    np.testing.assert_allclose(np.asarray(w), np.sqrt(mg / 4 / float(p.kf)), rtol=1e-14)
    assert np.ptp(np.asarray(w)) == 0.0
    U_out, w_next, info = act.step(w, act.prepare(U, p), p, 1e-3)
    np.testing.assert_allclose(np.asarray(U_out), np.asarray(U), rtol=1e-14, atol=1e-14 * mg)
    np.testing.assert_array_equal(np.asarray(w_next), np.asarray(w))
    assert float(R.Omega_r(info["omega"])) == 0.0 and not bool(info["saturated"])
    plant = act.feed(cfg.plant, info)
    x = cfg.model.initial_state(jnp.zeros(12))
    dx = cfg.model.rhs(x, U_out, jnp.zeros(6), plant)
    np.testing.assert_allclose(np.asarray(dx), 0.0, atol=1e-12)


@pytest.mark.parametrize("layout", ["x", "+"])
def test_allocation_inverts_the_mixer_and_desaturation_keeps_reachable_wrenches(layout):
    """mix(allocate(U)) = U, and every scheme returns M^-1 U where it is within the limits."""
    p = _cfg("paper-rotors").actuator_params
    rng = np.random.default_rng(0)
    U = jnp.asarray(rng.uniform([15, -0.3, -0.3, -0.05], [35, 0.3, 0.3, 0.05], (64, 4)).T)
    T = R.allocate(U, layout, p)
    np.testing.assert_allclose(np.asarray(R.mix(T, layout, p)), np.asarray(U), rtol=1e-12, atol=1e-12)
    assert float(T.min()) > float(p.T_min) and float(T.max()) < float(p.T_max)
    for scheme in R.DESATURATIONS:
        np.testing.assert_allclose(
            np.asarray(R.desaturate(U, scheme, layout, p)), np.asarray(T), rtol=1e-12, err_msg=scheme
        )


def test_desaturation_keeps_limits_and_its_priorities():
    """Wild commands: every scheme gives thrusts within [T_min, T_max]. The sequential scheme keeps
    roll and pitch torque and gives up yaw when only yaw is out of reach, and keeps the ratio of
    roll to pitch torque when they are; the Crazyflie cap keeps the torques when only thrust is."""
    p = _cfg("paper-rotors").actuator_params
    lo, hi = float(p.T_min), float(p.T_max)
    rng = np.random.default_rng(1)
    U = jnp.asarray(rng.uniform([-10, -20, -20, -5], [80, 20, 20, 5], (256, 4)).T)
    for scheme in R.DESATURATIONS:
        T = np.asarray(R.desaturate(U, scheme, "x", p))
        assert T.min() >= lo * (1 - 1e-12) and T.max() <= hi * (1 + 1e-12), scheme
    # only yaw out of reach: roll, pitch and thrust exact, yaw reduced, not reversed
    U_yaw = jnp.asarray([30.0, 0.5, -0.4, 3.0])[:, None]
    W = np.asarray(R.mix(R.desaturate(U_yaw, "sequential", "x", p), "x", p))[:, 0]
    np.testing.assert_allclose(W[:3], np.asarray(U_yaw)[:3, 0], rtol=1e-12)
    assert 0.0 < W[3] < 3.0
    # roll and pitch out of reach: their ratio kept
    U_rp = jnp.asarray([30.0, 8.0, -4.0, 0.0])[:, None]
    W = np.asarray(R.mix(R.desaturate(U_rp, "sequential", "x", p), "x", p))[:, 0]
    np.testing.assert_allclose(W[1] / W[2], -2.0, rtol=1e-12)
    assert abs(W[1]) < 8.0
    # too much thrust only: the cap lowers all four rotors, torques kept
    U_T = jnp.asarray([49.5, 0.4, 0.0, 0.0])[:, None]
    W = np.asarray(R.mix(R.desaturate(U_T, "crazyflie", "x", p), "x", p))[:, 0]
    np.testing.assert_allclose(W[1:], np.asarray(U_T)[1:, 0], atol=1e-12)
    assert W[0] < 49.0


def test_motor_lag_reaches_63_percent_at_tau_up_and_down():
    """A rotor-speed step reaches 1 - 1/e of its size at t = tau (to 1 %), with tau_up when speeding
    up and tau_down when slowing down."""
    p = dataclasses.replace(
        _cfg("paper-rotors").actuator_params,
        tau_up=jnp.asarray(0.05),
        tau_down=jnp.asarray(0.02),
    )
    h = 1e-3
    for w0, w1, tau in ((300.0, 800.0, 0.05), (800.0, 300.0, 0.02)):
        w = jnp.full((4,), w0)
        for _ in range(round(tau / h)):
            w = R.lag(w, jnp.full((4,), w1), p, h)
        share = (float(w[0]) - w0) / (w1 - w0)
        assert share == pytest.approx(1 - np.exp(-1), rel=0.01)


def test_omega_r_enters_eq1_as_written():
    """Spinning rotors with w1 - w2 + w3 - w4 != 0: the actuator feeds Omega_r into the plant, and
    the attitude rows of eq. (1) carry b1 Omega_r dtheta and -b2 Omega_r dphi."""
    cfg = _cfg("paper-rotors")
    p = cfg.actuator_params
    w = jnp.asarray([700.0, 650.0, 720.0, 600.0])
    act = Rotors(lag=True)
    U, _, info = act.step(w, act.prepare(jnp.asarray([25.0, 0.0, 0.0, 0.0]), p), p, 1e-3)
    Om = 700.0 - 650.0 + 720.0 - 600.0
    assert float(R.Omega_r(info["omega"])) == pytest.approx(Om)
    plant = cfg.actuator.feed(cfg.plant, info)
    x = jnp.zeros(12).at[7].set(0.3).at[9].set(-0.2).at[11].set(0.1)  # dphi, dtheta, dpsi
    dx = np.asarray(Q.dynamics(x, U, jnp.zeros(6), plant))
    a, b, c, f = (np.asarray(v) for v in (plant.a, plant.b, plant.c, plant.f))
    dphi, dth, dpsi = 0.3, -0.2, 0.1
    U = np.asarray(U)
    assert dx[7] == pytest.approx(a[0] * dth * dpsi + b[0] * Om * dth + f[0] * U[1] - c[3] * dphi, rel=1e-12)
    assert dx[9] == pytest.approx(a[1] * dphi * dpsi - b[1] * Om * dphi + f[1] * U[2] - c[4] * dth, rel=1e-12)
    assert b[0] * Om * dth != 0.0


def test_a_rollout_keeps_logged_thrusts_in_their_limits():
    """The paper gains on paper-rotors saturate the rotors; the logged thrusts stay in the limits,
    speeds are those thrusts' and the saturation flag is raised."""
    cfg = jaxsmc.build(
        jaxsmc.load("paper-rotors", overrides=["sim.T=1"], gains_file="tuning/gains/paper.toml"),
        np.float64,
    )
    tr = jaxsmc.simulate(cfg).traj
    T = np.asarray(tr.actuator["thrust"])
    p = cfg.actuator_params
    assert T.shape == (500, 4)
    assert T.min() >= float(p.T_min) * (1 - 1e-12) and T.max() <= float(p.T_max) * (1 + 1e-12)
    np.testing.assert_allclose(T, float(p.kf) * np.asarray(tr.actuator["omega"]) ** 2, rtol=1e-12)
    assert np.asarray(tr.actuator["saturated"]).any()


def test_surrogate_clip_sees_past_the_limits():
    """Exact clip: zero derivative past a limit; ste: the same value and a nonzero derivative."""
    x = jnp.asarray([2.0, 0.5, -1.2])
    exact = jax.jacfwd(lambda v: make("exact").clip(v, 0.0, 1.0))(x)
    ste_val = make("ste").clip(x, 0.0, 1.0)
    ste = jax.jacfwd(lambda v: make("ste").clip(v, 0.0, 1.0))(x)
    np.testing.assert_array_equal(np.asarray(ste_val), [1.0, 0.5, 0.0])
    assert float(exact[0, 0]) == 0.0 and float(ste[0, 0]) > 0.0 and float(ste[2, 2]) > 0.0
    assert float(ste[1, 1]) == pytest.approx(1.0, abs=1e-3)


def _cost(cfg, lam1):
    g = cfg.gains.replace(lam1=lam1)
    m = jaxsmc.simulate(dataclasses.replace(cfg, gains=g), store=False).metrics
    return jnp.sum(m.ise)


def test_gradients_through_the_limits():
    """paper-rotors with the paper gains saturates from t = 0. In 'smooth' mode (a smooth closed
    loop) the gradient of the ISE in lam1 equals central finite differences; in 'ste' mode it is
    finite and nonzero."""
    raw = jaxsmc.load("paper-rotors", overrides=["sim.T=0.3"], gains_file="tuning/gains/paper.toml")
    base = jaxsmc.build(raw, np.float64)
    lam1 = base.gains["lam1"]
    smooth = dataclasses.replace(base, ops=make("smooth"))
    g = jax.grad(lambda v: _cost(smooth, v))(lam1)
    h = 1e-4 * np.asarray(lam1)
    for i in (0, 3):
        e = jnp.zeros(6).at[i].set(h[i])
        fd = (_cost(smooth, lam1 + e) - _cost(smooth, lam1 - e)) / (2 * h[i])
        assert float(g[i]) == pytest.approx(float(fd), rel=1e-4, abs=1e-9)
    ste = dataclasses.replace(base, ops=make("ste"))
    g = np.asarray(jax.grad(lambda v: _cost(ste, v))(lam1))
    assert np.all(np.isfinite(g)) and np.any(g != 0)


@pytest.mark.parametrize(
    "over, field",
    [
        (["actuator.w_max=400"], "actuator.w_max"),  # thrust-to-weight 0.32
        (["plant.m=0"], "plant.m"),
        (["plant.Jx=-1"], "plant.Jx"),
        (["actuator.tau_up=0"], "actuator.tau_up"),
        (["actuator.desaturation=px5"], "actuator.desaturation"),
        (["sim.plant_dt=0.0015"], "sim.dt"),
        (["actuator.w_min=2000"], "actuator.w_max"),
        (["controller.surface=lsmc"], "controller.anti_windup"),
    ],
)
def test_bad_airframes_are_refused_naming_the_field(over, field):
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        jaxsmc.load("paper-rotors", overrides=over)


def test_no_lag_needs_no_time_constant_and_follows_the_command_at_once():
    cfg = _cfg("paper-rotors", "actuator.lag=false", "actuator.tau_up=0", "actuator.tau_down=0")
    assert cfg.actuator == Rotors(layout="x", desaturation="sequential", lag=False)
    p = cfg.actuator_params
    U = jnp.asarray([30.0, 0.2, -0.1, 0.01])
    w_old = jnp.full((4,), 500.0)
    U_out, w, info = cfg.actuator.step(w_old, cfg.actuator.prepare(U, p), p, 1e-3)
    np.testing.assert_allclose(np.asarray(U_out), np.asarray(U), rtol=1e-12)
    np.testing.assert_array_equal(np.asarray(w), np.asarray(info["omega_cmd"]))


def test_cli_refuses_an_airframe_that_cannot_fly(tmp_path, capsys):
    from jaxsmc.cli.main import main

    rc = main(["simulate", "--preset", "crazyflie", "--set", "actuator.w_max=1000", "--out", str(tmp_path)])
    assert rc == 2
    msg = capsys.readouterr().err.strip()
    assert "\n" not in msg and "actuator.w_max" in msg and "thrust-to-weight" in msg


@pytest.mark.parametrize("preset", AIRFRAMES)
def test_every_scenario_family_runs_on_every_airframe(preset):
    """One spec with every family on: scenarios scaled by the airframe's [scale] (rest offsets within
    length x the range, at rest and level), and finite metrics for every scenario that did not
    diverge (a divergence is flagged, not a NaN)."""
    from jaxsmc.batch import families
    from jaxsmc.batch import scenarios as S

    spec = families.validate_spec({fam: {} for fam in families.FAMILIES})
    cfg = jaxsmc.build(jaxsmc.load(preset, overrides=["sim.T=0.4"]))
    sc = S.sample(S.split_key(0, "test"), spec, 8)
    c = S.apply(cfg, sc)
    length = float(cfg.scale.length)
    r0 = np.asarray(jaxsmc.control.references.at(cfg.reference, jnp.zeros(()))[0])
    rest = np.asarray(c.x0)
    offsets = rest[[0, 2, 4]] - r0[:3, None]
    # rest offsets up to 1, initial offsets up to 0.5, both times length
    assert np.abs(offsets).max() <= length * (1.0 + 0.5) + 1e-6
    m = jaxsmc.simulate(c, store=False).metrics
    ok = ~np.asarray(m.diverged)
    assert ok.any()
    for name in ("itae", "tv_rate", "sat_share"):
        assert np.isfinite(np.asarray(getattr(m, name))[..., ok]).all(), name


def test_conditioning_keeps_the_surfaces_and_adaptive_gains_from_winding_up():
    """The paper gains on paper-rotors saturate the tilt limit and the rotors for most of the first
    2 s. Without anti-windup the sliding variables reach tens to hundreds and zeta1 climbs; with the
    surface's integral conditioned they stay an order of magnitude smaller and zeta1 stays lower on
    every channel."""
    out = {}
    for aw in ("off", "conditioned"):
        raw = jaxsmc.load(
            "paper-rotors",
            overrides=[
                "sim.T=2",
                f"controller.anti_windup={aw}",
                "controller.switching=adaptive_st",  # the paper's law: zeta1 unbounded
                "controller.tilt_yaw=reference",
                "plant.kind=quadrotor",  # as measured on eq. (1)
            ],
            gains_file="tuning/gains/paper.toml",
        )
        tr = jaxsmc.simulate(jaxsmc.build(raw, np.float64)).traj
        out[aw] = (np.abs(np.asarray(tr.S)).max(0), np.asarray(tr.zeta1)[-1])
    S_off, z_off = out["off"]
    S_con, z_con = out["conditioned"]
    assert np.all(S_con < 0.2 * S_off)
    assert np.all(z_con < z_off)


@pytest.mark.parametrize("scheme", R.DESATURATIONS)
def test_realized_wrench_is_the_mix_of_the_desaturated_thrusts(scheme):
    """What a saturation-aware controller is told it gets equals the mixer of the thrusts the
    rotors are given (the sequential scheme reads it off its steps)."""
    p = _cfg("paper-rotors").actuator_params
    rng = np.random.default_rng(2)
    U = jnp.asarray(rng.uniform([-10, -20, -20, -5], [80, 20, 20, 5], (256, 4)).T)
    want = R.mix(R.desaturate(U, scheme, "x", p), "x", p)
    np.testing.assert_allclose(
        np.asarray(R.realized(U, scheme, "x", p)), np.asarray(want), rtol=1e-10, atol=1e-10
    )
