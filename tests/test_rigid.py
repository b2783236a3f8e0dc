"""The rigid-body plant (jaxsmc.dynamics.rigid, plant.kind = "rigid"): properties with known answers."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxsmc
from jaxsmc.dynamics import quadrotor as Q
from jaxsmc.dynamics import rigid
from jaxsmc.sim.integrators import rk4


def _params(
    Jx=1.43e-5, Jy=1.43e-5, Jz=2.89e-5, Jxy=0.0, Jxz=0.0, Jyz=0.0, K=(0.0,) * 6, g=9.8, m=0.03, Jr=3e-8
):
    f = lambda v: jnp.asarray(v, jnp.float64)  # noqa: E731
    return rigid.RigidParams(
        g=f(g), m=f(m), Jx=f(Jx), Jy=f(Jy), Jz=f(Jz), Jxy=f(Jxy), Jxz=f(Jxz), Jyz=f(Jyz), Jr=f(Jr),
        K=f(K), Omega_r=f(0.0), dOmega_r=f(0.0),
    )  # fmt: skip


def _run(x, U, p, h, n):
    """``n`` RK4 steps of the rigid body with ``U`` held, the quaternion renormalised: states (n+1, 14)."""
    F = lambda t, s: rigid.dynamics(s, U, jnp.zeros(6), p)  # noqa: E731

    def step(s, _):
        s = rigid.normalize(rk4(F, 0.0, s, h))
        return s, s

    return jnp.concatenate([x[None], jax.lax.scan(step, x, None, length=n)[1]])


def test_torque_free_asymmetric_body_conserves_energy_and_momentum_through_the_intermediate_axis_flip():
    """J = diag(1, 2, 3) spun about the intermediate axis with a small perturbation: the spin flips
    (the Dzhanibekov effect), while the energy, the inertial angular momentum and |q| = 1 hold."""
    p = _params(Jx=1.0, Jy=2.0, Jz=3.0, g=0.0, Jr=0.0)
    x12 = jnp.zeros(12).at[7].set(1e-3).at[9].set(2.0).at[11].set(1e-3)  # Euler rates at level = body rates
    xs = _run(rigid.from_euler(x12), jnp.zeros(4), p, 1e-3, 40_000)  # 40 s
    E, L = jax.vmap(lambda s: rigid.energy_momentum(s, p))(xs)
    np.testing.assert_allclose(np.asarray(E), float(E[0]), rtol=1e-9)
    np.testing.assert_allclose(np.asarray(L), np.broadcast_to(np.asarray(L[0]), L.shape), atol=1e-9)
    np.testing.assert_allclose(np.asarray(jnp.sum(xs[:, 6:10] ** 2, axis=1)), 1.0, atol=1e-14)
    wq = np.asarray(xs[:, 11])
    assert wq.min() < -1.9 and wq.max() > 1.9  # the spin about y reversed at least once


def test_hover_is_an_exact_equilibrium():
    p = _params()
    x = rigid.from_euler(jnp.zeros(12).at[0].set(0.3).at[10].set(0.7))
    U = jnp.asarray([float(p.m * p.g), 0.0, 0.0, 0.0])
    np.testing.assert_allclose(np.asarray(rigid.dynamics(x, U, jnp.zeros(6), p))[:13], 0.0, atol=1e-14)


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_a_single_axis_rotation_from_level_equals_eq_1(axis):
    """Rotated about one body axis from level, with diagonal inertia and the same drag, the body
    rates are the Euler rates and the rigid body follows eq. (1) (1 s under held inputs, RK4)."""
    K = (1e-4, 2e-4, 3e-4, 1e-6, 2e-6, 3e-6)
    p = _params(K=K)
    qp = Q.PlantParams(p.g, p.m, p.Jx, p.Jy, p.Jz, p.Jr, p.K, p.Omega_r)
    torque = jnp.zeros(3).at[axis].set(1e-6)
    U = jnp.concatenate([jnp.asarray([float(p.m * p.g) * 1.02]), torque])
    x12 = jnp.zeros(12).at[0].set(0.1).at[6 + 2 * axis].set(0.2).at[7 + 2 * axis].set(-0.5)
    h, n = 1e-3, 1000
    rb = jax.vmap(rigid.observe)(_run(rigid.from_euler(x12), U, p, h, n))
    F = lambda t, s: Q.dynamics(s, U, jnp.zeros(6), qp)  # noqa: E731
    eq1 = jax.lax.scan(lambda s, _: (rk4(F, 0.0, s, h),) * 2, x12, None, length=n)[1]
    np.testing.assert_allclose(np.asarray(rb[1:]), np.asarray(eq1), rtol=1e-9, atol=1e-11)
    assert abs(float(eq1[-1, 6 + 2 * axis]) - 0.2) > 0.05  # it did rotate


def test_at_level_the_body_rate_rows_are_eq_1s_with_gyroscopic_and_rotor_terms():
    """At level attitude body rates are Euler rates, so the angular accelerations are eq. (1)'s
    rate rows, gyroscopic coupling a_i and the rotors' b_i Omega_r included: the signs agree."""
    p = _params(Jx=1.2e-5, Jy=1.6e-5, Jz=2.9e-5)
    p = rigid.RigidParams(**{**p.__dict__, "Omega_r": jnp.asarray(1500.0)})
    qp = Q.PlantParams(p.g, p.m, p.Jx, p.Jy, p.Jz, p.Jr, p.K, p.Omega_r)
    w = jnp.asarray([0.7, -1.3, 2.1])
    x12 = jnp.zeros(12).at[7].set(w[0]).at[9].set(w[1]).at[11].set(w[2])
    U = jnp.asarray([0.3, 2e-6, -1e-6, 5e-7])
    d = jnp.asarray([0.0, 0.0, 0.0, 0.4, -0.2, 0.1])
    rb = rigid.dynamics(rigid.from_euler(x12), U, d, p)[10:13]
    eq1 = Q.dynamics(x12, U, d, qp)[jnp.asarray([7, 9, 11])]
    np.testing.assert_allclose(np.asarray(rb), np.asarray(eq1), rtol=1e-12)


def test_the_spin_up_of_the_rotors_is_a_yaw_reaction_torque():
    p = rigid.RigidParams(**{**_params().__dict__, "dOmega_r": jnp.asarray(4e4)})
    dx = rigid.dynamics(rigid.from_euler(jnp.zeros(12)), jnp.asarray([0.294, 0, 0, 0]), jnp.zeros(6), p)
    np.testing.assert_allclose(float(dx[12]), 3e-8 * 4e4 / 2.89e-5, rtol=1e-12)
    np.testing.assert_allclose(np.asarray(dx[10:12]), 0.0, atol=1e-15)


def test_the_full_inertia_is_inverted_and_couples_the_axes():
    J = np.array([[1.4e-5, 2e-7, -3e-7], [2e-7, 1.5e-5, 4e-7], [-3e-7, 4e-7, 2.9e-5]])
    p = _params(Jx=J[0, 0], Jy=J[1, 1], Jz=J[2, 2], Jxy=J[0, 1], Jxz=J[0, 2], Jyz=J[1, 2])
    xx, xy, xz, yy, yz, zz = (float(a) for a in rigid.inertia_inverse(p))
    Jinv = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    np.testing.assert_allclose(Jinv @ J, np.eye(3), atol=1e-12)
    tau = np.array([1e-6, 0.0, 0.0])  # roll torque at rest: the products of inertia tilt the response
    U = jnp.asarray([0.0, *tau])
    dw = np.asarray(rigid.dynamics(rigid.from_euler(jnp.zeros(12)), U, jnp.zeros(6), p)[10:13])
    np.testing.assert_allclose(dw, Jinv @ tau, rtol=1e-12)


def test_the_observed_state_round_trips_and_yaw_is_unwrapped():
    rng = np.random.default_rng(0)
    x12 = jnp.asarray(rng.uniform(-1, 1, (12, 64)) * np.array([[1, 1, 1, 1, 1, 1, 3, 1, 1.4, 1, 3, 1]]).T)
    np.testing.assert_allclose(np.asarray(rigid.observe(rigid.from_euler(x12))), np.asarray(x12), atol=1e-12)
    # a yaw spin at 2 rad/s for 5 s: psi grows to 10 rad without 2 pi jumps
    xs = _run(rigid.from_euler(jnp.zeros(12).at[11].set(2.0)), jnp.zeros(4), _params(g=0.0), 1e-3, 5000)
    psi = np.asarray(jax.vmap(rigid.observe)(xs)[:, 10])
    np.testing.assert_allclose(psi, 2.0 * 1e-3 * np.arange(5001), atol=1e-9)


def _hover_cfg(preset, **over):
    raw = jaxsmc.load(
        preset,
        overrides={
            "plant.kind": "rigid",
            "reference.kind": "hover",
            "reference.target": [0.5, -0.5, 2.0],
            "disturbance.amplitude": 0.0,
            "sim.T": 1.0,
            "sim.x0": [0.5, 0, -0.5, 0, 2.0, 0, 0, 0, 0, 0, 0, 0],
            **over,
        },
    )
    return jaxsmc.build(raw, np.float64)


def test_closed_loop_hover_on_the_rigid_body_needs_only_gravity_cancelling_thrust():
    cfg = _hover_cfg("paper")
    res = jaxsmc.simulate(cfg)
    mg = float(cfg.plant.m * cfg.plant.g)
    U = np.asarray(res.traj.U)
    np.testing.assert_allclose(U[:, 0], mg, rtol=1e-12)
    np.testing.assert_allclose(U[:, 1:], 0.0, atol=1e-12 * mg)
    assert np.max(np.abs(np.asarray(res.traj.e))) < 1e-12 and not bool(res.metrics.diverged)
    assert res.traj.x.shape[1] == 12 and res.final.x.shape[0] == 14


def test_near_hover_on_rotors_the_rigid_body_flies_as_eq_1():
    """On the Crazyflie's rotors the hover is not exact (the super-twisting law's square root lifts
    rounding to a motion of rates up to 0.2 rad/s at a few mrad of tilt); there, with a diagonal
    inertia and without the rotors' inertia, positions, roll and pitch of the rigid body follow
    eq. (1)'s to 2 % of each one's range (measured: 1.1 % at most, on the velocities). The yaw
    does not: at these rates the Euler yaw acceleration has a kinematic term q dphi that eq. (1)
    lacks."""
    run = lambda k, **o: np.asarray(  # noqa: E731
        jaxsmc.simulate(_hover_cfg("crazyflie", **{"plant.kind": k, "plant.Jr": 0.0, **o})).traj.x
    )
    diagonal = {"plant.Jxy": 0.0, "plant.Jxz": 0.0, "plant.Jyz": 0.0}  # eq. (1) has no products of inertia
    x_eq1, x_rb = run("quadrotor"), run("rigid", **diagonal)
    assert np.max(np.abs(x_eq1[:, [0, 2, 4]] - [0.5, -0.5, 2.0])) < 1e-3
    scale = np.abs(x_eq1[:, :10]).max(0)  # each column to 2 % of its range
    assert np.all(np.abs(x_rb[:, :10] - x_eq1[:, :10]).max(0) <= 2e-2 * scale + 1e-9)


def test_the_rigid_body_takes_its_own_plant_keys_and_names_unknown_ones():
    raw = jaxsmc.load("paper", overrides=["plant.kind=rigid", "plant.Jxy=1e-7"])
    assert raw["plant"]["Jxy"] == 1e-7 and raw["plant"]["Jyz"] == 0.0
    assert isinstance(jaxsmc.build(raw).plant, rigid.RigidParams)
    with pytest.raises(jaxsmc.ConfigError, match="unknown key 'plant.Jxy'"):
        jaxsmc.load("paper", overrides=["plant.Jxy=1e-7"])  # eq. (1) has no products of inertia
    eq1 = jaxsmc.load("crazyflie", overrides=["plant.kind=quadrotor"])  # the same airframe as eq. (1)
    assert "Jxy" not in eq1["plant"] and eq1["plant"]["Jx"] == jaxsmc.load("crazyflie")["plant"]["Jx"]
    with pytest.raises(jaxsmc.ConfigError, match="plant.kind: expected one of"):
        jaxsmc.load("crazyflie", overrides=["plant.kind=rigid_body"])
