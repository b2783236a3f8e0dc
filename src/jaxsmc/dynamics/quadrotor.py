r"""Quadrotor plant of eq. (1): twelve states, four inputs.

Shapes: ``(12, *batch)`` for the state, ``(4, *batch)`` for U and ``(6, *batch)`` for d, batch
axes trailing (none for one scenario); parameters are scalars of shape ``batch`` or broadcastable.

State, in the paper's order, shape ``(12,)``:
:math:`x = (x, \dot x, y, \dot y, z, \dot z, \phi, \dot\phi, \theta, \dot\theta, \psi, \dot\psi)`
(m, m/s, rad, rad/s). Input :math:`U = (U_1, U_2, U_3, U_4)`: thrust (N) and three torques (N m).
Disturbance :math:`d = (d_x, d_y, d_z, d_\phi, d_\theta, d_\psi)` in m/s² and rad/s².

.. math::

    \ddot x &= (\cos\phi\sin\theta\cos\psi + \sin\phi\sin\psi)\,U_1/m - c_1\dot x + d_x \\
    \ddot y &= (\cos\phi\sin\theta\sin\psi - \sin\phi\cos\psi)\,U_1/m - c_2\dot y + d_y \\
    \ddot z &= \cos\phi\cos\theta\,U_1/m - g - c_3\dot z + d_z \\
    \ddot\phi &= a_1\dot\theta\dot\psi + b_1\Omega_r\dot\theta + f_1 U_2 - c_4\dot\phi + d_\phi \\
    \ddot\theta &= a_2\dot\phi\dot\psi - b_2\Omega_r\dot\phi + f_2 U_3 - c_5\dot\theta + d_\theta \\
    \ddot\psi &= a_3\dot\phi\dot\theta + f_3 U_4 - c_6\dot\psi + d_\psi

with :math:`a_1 = (J_y-J_z)/J_x`, :math:`a_2 = (J_z-J_x)/J_y`, :math:`a_3 = (J_x-J_y)/J_z`,
:math:`b_1 = J_r/J_x`, :math:`b_2 = J_r/J_y`, :math:`c_{1..3} = K_{x,y,z}/m`,
:math:`c_4 = K_\phi/J_x`, :math:`c_5 = K_\theta/J_y`, :math:`c_6 = K_\psi/J_z` and
:math:`f_{1,2,3} = 1/J_{x,y,z}` (reading: the paper's f-list is shifted by one).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from .._pytree import Array, pytree_dataclass
from .._xla.tactics import sincos


class Eq1Coefficients:
    """The coefficients of eq. (1) from a parameter set with ``m``, ``Jx``, ``Jy``, ``Jz``, ``Jr``
    and ``K`` (:class:`PlantParams`, and the rigid body's as the nominal model a controller takes)."""

    m: Array
    Jx: Array
    Jy: Array
    Jz: Array
    Jr: Array
    K: Array

    @property
    def a(self) -> jax.Array:
        """Gyroscopic coefficients :math:`(a_1, a_2, a_3)`, shape ``(3,)``."""
        return jnp.stack(
            [(self.Jy - self.Jz) / self.Jx, (self.Jz - self.Jx) / self.Jy, (self.Jx - self.Jy) / self.Jz]
        )

    @property
    def b(self) -> jax.Array:
        """Rotor coefficients :math:`(b_1, b_2)`, shape ``(2,)``."""
        return jnp.stack([self.Jr / self.Jx, self.Jr / self.Jy])

    @property
    def c(self) -> jax.Array:
        """Drag coefficients :math:`c_1..c_6`, shape ``(6,)``."""
        inertia = jnp.stack([self.m, self.m, self.m, self.Jx, self.Jy, self.Jz])
        return jnp.asarray(self.K) / inertia

    @property
    def f(self) -> jax.Array:
        """Input gains :math:`(f_1, f_2, f_3) = (1/J_x, 1/J_y, 1/J_z)`, shape ``(3,)``."""
        return 1.0 / jnp.stack([self.Jx, self.Jy, self.Jz])


@pytree_dataclass
class PlantParams(Eq1Coefficients):
    """Physical parameters; every field is a leaf, so it can be perturbed per scenario or differentiated.

    Attributes:
        g: gravity, m/s².  m: mass, kg.
        Jx, Jy, Jz: body inertias, kg m².  Jr: rotor inertia, kg m².
        K: drag coefficients ``(Kx, Ky, Kz, Kphi, Ktheta, Kpsi)``, shape ``(6,)``.
        Omega_r: rotor relative speed, rad/s (0 in the paper preset; kept so a rotor model can feed it).
    """

    g: Array
    m: Array
    Jx: Array
    Jy: Array
    Jz: Array
    Jr: Array
    K: Array
    Omega_r: Array


def scaled(p, mass, inertia, drag):
    r"""``p`` (parameters with eq. (1)'s ``m``, ``Jx``, ``Jy``, ``Jz``, ``K``) with the mass times
    :math:`1 + \delta_m` ``mass (*batch)``, the principal inertias times :math:`1 + \delta_J`
    ``inertia (3, *batch)`` and the drag coefficients times :math:`1 + \delta_K`
    ``drag (6 or 1, *batch)``: :meth:`jaxsmc.contracts.Plant.scaled` of eq. (1)'s plants."""
    J = jnp.unstack(inertia)
    return dataclasses.replace(
        p,
        m=p.m * (1 + mass),
        Jx=p.Jx * (1 + J[0]),
        Jy=p.Jy * (1 + J[1]),
        Jz=p.Jz * (1 + J[2]),
        K=p.K * (1 + drag),
    )


def coefficients(p: PlantParams) -> tuple:
    """``(m, g, Omega_r, a (3,), b (2,), c (6,), f (3,))``: what eq. (1) reads of the parameters."""
    return (p.m, p.g, p.Omega_r, p.a, p.b, p.c, p.f)


def trig(x: jax.Array) -> tuple[jax.Array, jax.Array]:
    r"""Sines and cosines of :math:`(\phi, \theta, \psi)`, each ``(3, *batch)``."""
    r = jnp.unstack(x)
    return sincos(jnp.stack([r[6], r[8], r[10]]))


def thrust_direction(sin, cos) -> tuple:
    r"""The rows of :math:`R = (c\phi\, s\theta\, c\psi + s\phi\, s\psi,\; c\phi\, s\theta\, s\psi
    - s\phi\, c\psi,\; c\phi\, c\theta)`: the body z axis in the inertial frame."""
    (sphi, sth, spsi), (cphi, cth, cpsi) = jnp.unstack(sin), jnp.unstack(cos)
    return (cphi * sth * cpsi + sphi * spsi, cphi * sth * spsi - sphi * cpsi, cphi * cth)


def coupling_rows(dphi, dth, dpsi, a, b, Omega_r) -> tuple:
    r"""Gyroscopic and rotor coupling of the attitude rows of eq. (1):
    :math:`(a_1\dot\theta\dot\psi + b_1\Omega_r\dot\theta,\; a_2\dot\phi\dot\psi - b_2\Omega_r\dot\phi,\;
    a_3\dot\phi\dot\theta)`."""
    (a1, a2, a3), (b1, b2) = jnp.unstack(a), jnp.unstack(b)
    return (a1 * dth * dpsi + b1 * Omega_r * dth, a2 * dphi * dpsi - b2 * Omega_r * dphi, a3 * dphi * dth)


def coupling(rates: jax.Array, p: PlantParams) -> jax.Array:
    r"""The coupling terms of :func:`coupling_rows` for ``rates`` :math:`= (\dot\phi, \dot\theta,
    \dot\psi)` ``(3, ...)``, stacked to ``(3, ...)`` (the controller cancels them)."""
    dphi, dth, dpsi = jnp.unstack(rates)
    return jnp.stack(coupling_rows(dphi, dth, dpsi, p.a, p.b, p.Omega_r))


def rhs(x, U, d, coef, sin, cos) -> jax.Array:
    """Eq. (1) from the state, the inputs, the full-shape disturbance, :func:`coefficients` and
    the :func:`trig` of the state: ``dstate (12, *batch)``."""
    m, g, Omega_r, a, b, c, f = coef
    _, vx, _, vy, _, vz, _, dphi, _, dth, _, dpsi = jnp.unstack(x)
    c1, c2, c3, c4, c5, c6 = jnp.unstack(c)
    f1, f2, f3 = jnp.unstack(f)
    dx, dy, dz, dp, dq, dr = jnp.unstack(d)
    U1, U2, U3, U4 = jnp.unstack(U)
    Rx, Ry, Rz = thrust_direction(sin, cos)
    k1, k2, k3 = coupling_rows(dphi, dth, dpsi, a, b, Omega_r)
    thrust = U1 / m
    return jnp.stack(
        [
            vx,
            Rx * thrust - c1 * vx + dx,
            vy,
            Ry * thrust - c2 * vy + dy,
            vz,
            Rz * thrust - g - c3 * vz + dz,
            dphi,
            k1 + f1 * U2 - c4 * dphi + dp,
            dth,
            k2 + f2 * U3 - c5 * dth + dq,
            dpsi,
            k3 + f3 * U4 - c6 * dpsi + dr,
        ]
    )


def dynamics(x: jax.Array, U: jax.Array, d: jax.Array, p: PlantParams) -> jax.Array:
    """Right-hand side of eq. (1): ``(state (12,), U (4,), d (6,), params) -> dstate (12,)``
    (batch axes trailing). Differentiated by JAX; :mod:`jaxsmc._xla.quadrotor_vjp` attaches a
    hand-written backward pass to the same function."""
    d = jnp.broadcast_to(d, d.shape[:1] + x.shape[1:])
    return rhs(x, U, d, coefficients(p), *trig(x))


def position(x: jax.Array) -> jax.Array:
    """Tracked outputs ``(x, y, z, psi)`` of a state, shape ``(4,)``."""
    r = jnp.unstack(x)
    return jnp.stack([r[0], r[2], r[4], r[10]])
