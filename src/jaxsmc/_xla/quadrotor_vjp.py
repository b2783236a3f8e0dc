r"""A hand-written backward pass of eq. (1), attached to :func:`jaxsmc.dynamics.quadrotor.rhs`.

Reverse mode through :func:`dynamics` goes through :func:`_bwd`: each cotangent is assembled in one
kernel and only the state, the inputs, the sines and the cosines are kept, where JAX's own
transpose of eq. (1) kept 19 intermediates a stage and summed row cotangents in concatenations
XLA:CPU does not vectorise (docs/performance.md). The coefficients' dependence on the physical
parameters is left to JAX. Forward mode (``jax.jvp``) cannot go through a custom VJP: the
adjoint's ``hand_vjp=False`` selects the plain function. Tested equal to JAX's VJP of the plain
function (``tests/test_xla.py``).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ..dynamics.quadrotor import PlantParams, coefficients, rhs, thrust_direction, trig
from .tactics import sum_to, vary_like


def dynamics(x: jax.Array, U: jax.Array, d: jax.Array, p: PlantParams) -> jax.Array:
    """:func:`jaxsmc.dynamics.quadrotor.dynamics` with the hand-written backward pass."""
    d = jnp.broadcast_to(d, d.shape[:1] + x.shape[1:])
    # Inside shard_map every input must vary along the same mesh axes as the cotangents the
    # backward pass returns (a replicated disturbance, say, would not).
    args = (x, U, d, coefficients(p))
    return _rhs(*vary_like(args, args))


@jax.custom_vjp
def _rhs(x, U, d, coef):
    return rhs(x, U, d, coef, *trig(x))


def _fwd(x, U, d, coef):
    sin, cos = trig(x)
    # the state, sines and cosines kept as one array: one kernel writes them into the gradient's
    # residual stack, where three arrays took three (docs/performance.md)
    return rhs(x, U, d, coef, sin, cos), (jnp.concatenate([x, sin, cos]), U, coef)


def _interleave(even, odd):
    """The rows ``even[0], odd[0], even[1], odd[1], ...`` from two lists of rows.

    Built as two stacks interleaved along a new axis, not as one stack of every row: XLA:CPU does
    not fuse a concatenation of more than eight operands, so a twelve-row stack computed each row
    in a kernel of its own and copied the rows in another."""
    return jnp.stack([jnp.stack(even), jnp.stack(odd)], axis=1).reshape((2 * len(even),) + even[0].shape)


def _bwd(res, G):
    r"""Transpose of eq. (1)'s derivative. With :math:`T = U_1/m` and the thrust direction
    :math:`R` (:func:`~jaxsmc.dynamics.quadrotor.thrust_direction`), the cotangents :math:`g` of
    the accelerations (odd rows of ``G``) give :math:`\bar T = g_{xyz}\cdot R`,
    :math:`\bar U_1 = \bar T/m`, :math:`\bar\phi = T\,g_{xyz}\cdot \partial_\phi R` (likewise θ, ψ),
    and the velocity and rate cotangents from the drag and coupling terms; the even rows of ``G``
    (cotangents of the position and angle derivatives) add to the velocity and rate cotangents."""
    packed, U, coef = res
    x, sin, cos = jnp.split(packed, [12, 15])
    m, g, Or, a, b, c, f = coef
    _, vx, _, vy, _, vz, _, dphi, _, dth, _, dpsi = jnp.unstack(x)
    (sphi, sth, spsi), (cphi, cth, cpsi) = jnp.unstack(sin), jnp.unstack(cos)
    (a1, a2, a3), (b1, b2) = jnp.unstack(a), jnp.unstack(b)
    c1, c2, c3, c4, c5, c6 = jnp.unstack(c)
    f1, f2, f3 = jnp.unstack(f)
    U1, U2, U3, U4 = jnp.unstack(U)
    G0, gx, G2, gy, G4, gz, G6, gp, G8, gq, G10, gr = jnp.unstack(G)
    thrust = U1 / m
    Rx, Ry, Rz = thrust_direction(sin, cos)
    ct_T = gx * Rx + gy * Ry + gz * Rz
    hx, hy, hz = gx * thrust, gy * thrust, gz * thrust
    zero = jnp.zeros_like(G0)
    ct_x = _interleave(
        [
            zero,
            zero,
            zero,
            hx * (cphi * spsi - sphi * sth * cpsi) - hy * (sphi * sth * spsi + cphi * cpsi) - hz * sphi * cth,
            cphi * cth * (hx * cpsi + hy * spsi) - hz * cphi * sth,
            hy * Rx - hx * Ry,
        ],
        [
            G0 - c1 * gx,
            G2 - c2 * gy,
            G4 - c3 * gz,
            G6 - c4 * gp + (a2 * dpsi - b2 * Or) * gq + a3 * dth * gr,
            G8 + (a1 * dpsi + b1 * Or) * gp - c5 * gq + a3 * dphi * gr,
            G10 + a1 * dth * gp + a2 * dphi * gq - c6 * gr,
        ],
    )
    ct_U = jnp.stack([ct_T / m, f1 * gp, f2 * gq, f3 * gr])
    ct_d = jnp.stack([gx, gy, gz, gp, gq, gr])
    ct_coef = (
        -ct_T * thrust / m,
        -gz,
        b1 * dth * gp - b2 * dphi * gq,
        jnp.stack([dth * dpsi * gp, dphi * dpsi * gq, dphi * dth * gr]),
        jnp.stack([Or * dth * gp, -Or * dphi * gq]),
        -jnp.stack([vx * gx, vy * gy, vz * gz, dphi * gp, dth * gq, dpsi * gr]),
        jnp.stack([U2 * gp, U3 * gq, U4 * gr]),
    )
    return ct_x, ct_U, ct_d, tuple(sum_to(ct, k) for ct, k in zip(ct_coef, coef))


_rhs.defvjp(_fwd, _bwd)
