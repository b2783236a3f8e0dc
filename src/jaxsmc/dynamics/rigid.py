r"""A quadrotor as a rigid body: unit-quaternion attitude, body rates, Euler's equations with the
full inertia, the rotors' gyroscopic term and the reaction torque of their spin-up.

State, shape ``(14, *batch)`` (:data:`STATE_NAMES`): position :math:`p` and velocity :math:`v`
in the inertial frame (m, m/s; :math:`z` up), the attitude quaternion
:math:`q = (q_w, q_x, q_y, q_z)` (body to inertial, unit norm), the body rates
:math:`\omega = (p, q, r)` (rad/s) and :math:`\psi_u`, the yaw unwrapped (rad): the integral of
the Euler yaw rate, used only to pick the branch of :math:`\psi` (an attitude estimator reports yaw
without :math:`2\pi` jumps). Input :math:`U = (T, \tau_x, \tau_y, \tau_z)` (N, N m, body frame).
Disturbance :math:`d = (d_x, d_y, d_z, d_\phi, d_\theta, d_\psi)`: accelerations (m/s²) in the
inertial frame and angular accelerations (rad/s²) about the body axes.

.. math::
    \dot p &= v, \qquad
    \dot v = R(q)\,e_3\,T/m - g\,e_3 - K_t v/m + d_t, \qquad
    \dot q = \tfrac12\, q \otimes (0, \omega), \\
    J\dot\omega &= \tau - \omega\times(J\omega + h_r) + J_r\dot\Omega_r\,e_3 - K_r\,\omega
    + J d_a, \qquad h_r = -J_r\Omega_r\,e_3, \\
    \dot\psi_u &= \frac{q\sin\phi + r\cos\phi}{\cos\theta}

with :math:`J` the full symmetric inertia tensor
:math:`\begin{pmatrix} J_x & J_{xy} & J_{xz}\\ J_{xy} & J_y & J_{yz}\\ J_{xz} & J_{yz} & J_z
\end{pmatrix}` (kg m²; the off-diagonal entries are the tensor's, :math:`-\int xy\,dm`),
:math:`K_t = \mathrm{diag}(K_x, K_y, K_z)` (N s/m) and :math:`K_r = \mathrm{diag}(K_\phi,
K_\theta, K_\psi)` (N m s/rad) linear drag, :math:`\Omega_r = \omega_1 - \omega_2 + \omega_3 -
\omega_4` the rotors' net speed about :math:`-z` (:mod:`jaxsmc.dynamics.rotors`; fed by the rotor
actuator with its rate :math:`\dot\Omega_r`) and :math:`J_r` one rotor's inertia. The rotors'
angular momentum :math:`h_r` gives the gyroscopic torque :math:`-\omega\times h_r = J_r\Omega_r
(q, -p, 0)`, the terms :math:`b_{1,2}\Omega_r` of eq. (1); its rate, the reaction torque of their
spin-up, :math:`-\dot h_r = J_r\dot\Omega_r e_3`.

Against eq. (1): with diagonal :math:`J`, a rotation about one body axis from level and the same
drag, the two agree exactly (body rates are Euler rates there); tilted, eq. (1) takes Euler rates
for body rates (``docs/airframes.md`` tabulates the gap).

Euler angles are ZYX (:math:`R = R_z(\psi)R_y(\theta)R_x(\phi)`, the rotation of eq. 1's thrust
direction), their rates :math:`\dot\phi = p + (q\sin\phi + r\cos\phi)\tan\theta`,
:math:`\dot\theta = q\cos\phi - r\sin\phi`, :math:`\dot\psi = (q\sin\phi + r\cos\phi)/\cos\theta`.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .._pytree import Array, pytree_dataclass
from .quadrotor import Eq1Coefficients

STATE_NAMES = ("x", "y", "z", "vx", "vy", "vz", "qw", "qx", "qy", "qz", "p", "q", "r", "psi_u")


@pytree_dataclass
class RigidParams(Eq1Coefficients):
    r"""Rigid-body parameters; every field a leaf (perturbed per scenario or differentiated).

    Attributes:
        g: gravity, m/s².  m: mass, kg.
        Jx, Jy, Jz: principal-axis entries of the inertia tensor, kg m².
        Jxy, Jxz, Jyz: its off-diagonal entries, kg m² (0 for a symmetric airframe).
        Jr: one rotor's inertia about its axis, kg m².
        K: linear drag ``(Kx, Ky, Kz, Kphi, Ktheta, Kpsi)``: translational (N s/m, inertial frame)
            and rotational (N m s/rad, body rates), shape ``(6,)``.
        Omega_r, dOmega_r: the rotors' net speed (rad/s) and its rate (rad/s²), set by the rotor
            actuator every plant step.

    Its coefficients :attr:`a`, :attr:`b`, :attr:`c`, :attr:`f` are eq. (1)'s for the diagonal of
    :math:`J` (:class:`~jaxsmc.dynamics.quadrotor.Eq1Coefficients`): what a controller built on
    eq. (1) takes as its nominal model of this airframe.
    """

    g: Array
    m: Array
    Jx: Array
    Jy: Array
    Jz: Array
    Jxy: Array
    Jxz: Array
    Jyz: Array
    Jr: Array
    K: Array
    Omega_r: Array
    dOmega_r: Array


def rotation(q) -> tuple:
    r"""The entries :math:`R_{ij}` (row-major, nine arrays) of the rotation of a unit quaternion
    :math:`q = (q_w, q_x, q_y, q_z)` ``(4, *batch)``, body to inertial."""
    w, x, y, z = jnp.unstack(q)
    return (
        1 - 2 * (y * y + z * z),
        2 * (x * y - w * z),
        2 * (x * z + w * y),
        2 * (x * y + w * z),
        1 - 2 * (x * x + z * z),
        2 * (y * z - w * x),
        2 * (x * z - w * y),
        2 * (y * z + w * x),
        1 - 2 * (x * x + y * y),
    )


def inertia_inverse(p: RigidParams) -> tuple:
    """The six distinct entries ``(xx, xy, xz, yy, yz, zz)`` of :math:`J^{-1}` (adjugate over
    determinant; elementwise, so batched parameters cost no matrix factorisation)."""
    Jx, Jy, Jz, Jxy, Jxz, Jyz = p.Jx, p.Jy, p.Jz, p.Jxy, p.Jxz, p.Jyz
    A = Jy * Jz - Jyz * Jyz
    B = Jxz * Jyz - Jxy * Jz
    C = Jxy * Jyz - Jy * Jxz
    D = Jx * Jz - Jxz * Jxz
    E = Jxy * Jxz - Jx * Jyz
    F = Jx * Jy - Jxy * Jxy
    det = Jx * A + Jxy * B + Jxz * C
    return A / det, B / det, C / det, D / det, E / det, F / det


def _mat(J6, v) -> tuple:
    """A symmetric matrix given by its entries ``(xx, xy, xz, yy, yz, zz)`` times a 3-vector."""
    xx, xy, xz, yy, yz, zz = J6
    a, b, c = v
    return (xx * a + xy * b + xz * c, xy * a + yy * b + yz * c, xz * a + yz * b + zz * c)


def euler_rates(R, w) -> tuple:
    r"""ZYX Euler angles :math:`(\phi, \theta)` and rates :math:`(\dot\phi, \dot\theta, \dot\psi)`
    from the rotation entries ``R`` and body rates ``w = (p, q, r)`` (no trigonometric calls:
    :math:`\cos\theta\,(\sin\phi, \cos\phi) = (R_{32}, R_{33})`, :math:`\sin\theta = -R_{31}`)."""
    R31, R32, R33 = R[6], R[7], R[8]
    p, q, r = w
    c2 = R32 * R32 + R33 * R33  # cos^2 theta
    ctheta = jnp.sqrt(c2)
    dpsi = (q * R32 + r * R33) / c2
    dphi = p - dpsi * R31
    dtheta = (q * R33 - r * R32) / ctheta
    phi = jnp.arctan2(R32, R33)
    theta = jnp.arctan2(-R31, ctheta)
    return phi, theta, dphi, dtheta, dpsi


def dynamics(x: jax.Array, U: jax.Array, d: jax.Array, p: RigidParams) -> jax.Array:
    """The rigid body's state derivative ``(14, *batch)`` (module docstring) from the state
    ``(14, *batch)``, the input ``(4, *batch)``, the disturbance ``(6, *batch)`` and the parameters."""
    d = jnp.broadcast_to(d, d.shape[:1] + x.shape[1:])
    _, _, _, vx, vy, vz, qw, qx, qy, qz, wp, wq, wr, _ = jnp.unstack(x)
    T, tx, ty, tz = jnp.unstack(U)
    dx, dy, dz, dp, dq, dr = jnp.unstack(d)
    Kx, Ky, Kz, Kp, Kq, Kr = jnp.unstack(p.K)
    R = rotation(jnp.stack([qw, qx, qy, qz]))
    a = T / p.m
    ax = R[2] * a - Kx * vx / p.m + dx
    ay = R[5] * a - Ky * vy / p.m + dy
    az = R[8] * a - p.g - Kz * vz / p.m + dz
    dqw = 0.5 * (-qx * wp - qy * wq - qz * wr)
    dqx = 0.5 * (qw * wp + qy * wr - qz * wq)
    dqy = 0.5 * (qw * wq + qz * wp - qx * wr)
    dqz = 0.5 * (qw * wr + qx * wq - qy * wp)
    J6 = (p.Jx, p.Jxy, p.Jxz, p.Jy, p.Jyz, p.Jz)
    h = _mat(J6, (wp, wq, wr))
    hz = h[2] - p.Jr * p.Omega_r  # rotors' momentum -Jr Omega_r e3
    # tau - w x (J w + h_r) + Jr dOmega_r e3 - K_r w
    mx = tx - (wq * hz - wr * h[1]) - Kp * wp
    my = ty - (wr * h[0] - wp * hz) - Kq * wq
    mz = tz - (wp * h[1] - wq * h[0]) + p.Jr * p.dOmega_r - Kr * wr
    ddp, ddq, ddr = _mat(inertia_inverse(p), (mx, my, mz))
    dpsi = (wq * R[7] + wr * R[8]) / (R[7] * R[7] + R[8] * R[8])
    return jnp.stack([vx, vy, vz, ax, ay, az, dqw, dqx, dqy, dqz, ddp + dp, ddq + dq, ddr + dr, dpsi])


def _wrap(a):
    return jnp.arctan2(jnp.sin(a), jnp.cos(a))


def observe(x: jax.Array) -> jax.Array:
    r"""What an attitude estimator delivers, in eq. (1)'s layout ``(12, *batch)``:
    :math:`(x, \dot x, y, \dot y, z, \dot z, \phi, \dot\phi, \theta, \dot\theta, \psi,
    \dot\psi)`, ZYX Euler angles with :math:`\psi` on the branch nearest :math:`\psi_u` (no
    :math:`2\pi` jumps) and their rates."""
    px, py, pz, vx, vy, vz, qw, qx, qy, qz, wp, wq, wr, psi_u = jnp.unstack(x)
    R = rotation(jnp.stack([qw, qx, qy, qz]))
    phi, theta, dphi, dtheta, dpsi = euler_rates(R, (wp, wq, wr))
    psi_q = jnp.arctan2(R[3], R[0])
    psi = psi_u + _wrap(psi_q - psi_u)
    return jnp.stack([px, vx, py, vy, pz, vz, phi, dphi, theta, dtheta, psi, dpsi])


def from_euler(x12: jax.Array) -> jax.Array:
    r"""The rigid-body state ``(14, *batch)`` of a state in eq. (1)'s layout ``(12, *batch)``
    (Euler angles and rates): the inverse of :func:`observe` for :math:`|\theta| < 90°`. Body
    rates :math:`p = \dot\phi - \sin\theta\,\dot\psi`, :math:`q = \cos\phi\,\dot\theta +
    \sin\phi\cos\theta\,\dot\psi`, :math:`r = -\sin\phi\,\dot\theta + \cos\phi\cos\theta\,\dot\psi`."""
    px, vx, py, vy, pz, vz, phi, dphi, theta, dtheta, psi, dpsi = jnp.unstack(x12)
    sf, cf = jnp.sin(phi / 2), jnp.cos(phi / 2)
    st, ct = jnp.sin(theta / 2), jnp.cos(theta / 2)
    sp, cp = jnp.sin(psi / 2), jnp.cos(psi / 2)
    qw = cf * ct * cp + sf * st * sp
    qx = sf * ct * cp - cf * st * sp
    qy = cf * st * cp + sf * ct * sp
    qz = cf * ct * sp - sf * st * cp
    s_phi, c_phi, s_th, c_th = jnp.sin(phi), jnp.cos(phi), jnp.sin(theta), jnp.cos(theta)
    wp = dphi - s_th * dpsi
    wq = c_phi * dtheta + s_phi * c_th * dpsi
    wr = -s_phi * dtheta + c_phi * c_th * dpsi
    return jnp.stack([px, py, pz, vx, vy, vz, qw, qx, qy, qz, wp, wq, wr, psi])


def normalize(x: jax.Array) -> jax.Array:
    """The state with its quaternion scaled to unit norm (after each integration step)."""
    q = x[6:10]
    return jnp.concatenate([x[:6], q / jnp.sqrt(jnp.sum(q * q, axis=0)), x[10:]])


def energy_momentum(x: jax.Array, p: RigidParams) -> tuple[jax.Array, jax.Array]:
    r"""Rotational kinetic energy :math:`\tfrac12\omega^\top J\omega` (J) and the angular momentum
    in the inertial frame :math:`R(q)\,J\omega` ``(3, *batch)`` (N m s), rotors at rest: what a
    torque-free body conserves."""
    w = (x[10], x[11], x[12])
    h = _mat((p.Jx, p.Jxy, p.Jxz, p.Jy, p.Jyz, p.Jz), w)
    R = rotation(x[6:10])
    L = jnp.stack([R[3 * i] * h[0] + R[3 * i + 1] * h[1] + R[3 * i + 2] * h[2] for i in range(3)])
    return 0.5 * (w[0] * h[0] + w[1] * h[1] + w[2] * h[2]), L
