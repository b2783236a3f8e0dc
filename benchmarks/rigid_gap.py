"""How far eq. (1) is from the rigid body, against tilt: the table of docs/airframes.md.

For random states of the ``crazyflie`` airframe (tilt in each bin, body rates up to ``--rate``
rad/s per axis, torques up to the rotors' and the hover thrust), the Euler-angle accelerations of
the rigid body (the time derivative of what it observes, by ``jax.jvp`` along its flow) against
eq. (1)'s at the same Euler state, with the same parameters and no rotor speed: the relative
error ``|eta''_eq1 - eta''_rigid| / |eta''_rigid|``, median and 90th percentile per bin.

    python benchmarks/rigid_gap.py
"""

from __future__ import annotations

import argparse

import jax
import jax.numpy as jnp
import numpy as np

BINS = ((0, 5), (5, 10), (10, 20), (20, 40), (40, 60))


def gap(preset: str = "crazyflie", n: int = 4096, rate: float = 3.0, seed: int = 0) -> list[tuple]:
    jax.config.update("jax_enable_x64", True)
    import jaxsmc
    from jaxsmc.dynamics import quadrotor as Q
    from jaxsmc.dynamics import rigid

    raw = jaxsmc.load(preset, overrides=["plant.kind=rigid"])
    p = jaxsmc.build(raw, np.float64).plant
    q = Q.PlantParams(p.g, p.m, p.Jx, p.Jy, p.Jz, p.Jr, p.K, p.Omega_r)
    ap = jaxsmc.build(raw, np.float64).actuator_params
    T_max = float(ap.T_max)
    arm = float(ap.arm)
    rng = np.random.default_rng(seed)
    rows = []
    for lo, hi in BINS:
        tilt = np.radians(rng.uniform(lo, hi, n))
        az = rng.uniform(0, 2 * np.pi, n)
        phi, theta = tilt * np.cos(az), tilt * np.sin(az)  # roll and pitch sharing the tilt
        psi = rng.uniform(-np.pi, np.pi, n)
        w = rng.uniform(-rate, rate, (3, n))
        x12 = np.zeros((12, n))
        x12[6], x12[8], x12[10] = phi, theta, psi
        x = rigid.from_euler(jnp.asarray(x12))
        x = x.at[10:13].set(jnp.asarray(w))  # body rates drawn directly
        torque = rng.uniform(-1, 1, (3, n)) * np.array([[arm * T_max], [arm * T_max], [0.1 * arm * T_max]])
        U = jnp.asarray(np.vstack([np.full((1, n), float(p.m * p.g)), torque]))
        d = jnp.zeros((6, n))
        y, dy = jax.jvp(rigid.observe, (x,), (rigid.dynamics(x, U, d, p),))
        eta_rb = dy[jnp.asarray([7, 9, 11])]
        eta_eq1 = Q.dynamics(y, U, d, q)[jnp.asarray([7, 9, 11])]
        err = np.asarray(jnp.linalg.norm(eta_eq1 - eta_rb, axis=0) / jnp.linalg.norm(eta_rb, axis=0))
        rows.append((lo, hi, float(np.median(err)), float(np.percentile(err, 90))))
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="crazyflie")
    ap.add_argument("--n", type=int, default=4096)
    ap.add_argument("--rate", type=float, default=3.0, help="body rates drawn in [-rate, rate] rad/s")
    a = ap.parse_args(argv)
    print(f"{a.preset}, body rates up to {a.rate:g} rad/s per axis, {a.n} states a bin")
    print("| tilt (deg) | eq. (1) angular-acceleration error, median | p90 |")
    print("|---|---|---|")
    for lo, hi, med, p90 in gap(a.preset, a.n, a.rate):
        print(f"| {lo}-{hi} | {100 * med:.1f} % | {100 * p90:.1f} % |")


if __name__ == "__main__":
    main()
