r"""Elementary nonlinearities of sliding-mode laws, exact in value and with finite derivatives.

All are the exact functions in the forward pass. Where the true derivative is infinite or undefined
(:math:`|x|^a` at 0 for :math:`a<1`, :math:`\arcsin` at ±1, a norm at 0) the derivative used is a
finite subgradient (0), by the "double ``where``" pattern, so reverse-mode gradients of a rollout
never become NaN because a sliding variable hit exactly zero.
"""

from __future__ import annotations

import jax.numpy as jnp


def spow(x, a):
    r""":math:`|x|^a` with derivative 0 at :math:`x = 0`."""
    ax = jnp.abs(x)
    nz = ax > 0
    safe = jnp.where(nz, ax, 1.0)
    return jnp.where(nz, safe ** a, 0.0)


def sig(x, a):
    r"""Eq. (6): :math:`\mathrm{sig}(x)^a = |x|^a\,\mathrm{sign}(x)`, with derivative 0 at :math:`x = 0`."""
    return spow(x, a) * jnp.sign(x)


def arcsin_clipped(x):
    r""":math:`\arcsin(\mathrm{clip}(x, -1, 1))` with derivative 0 where :math:`|x| \ge 1`."""
    inside = jnp.abs(x) < 1.0
    safe = jnp.where(inside, x, 0.0)
    return jnp.where(inside, jnp.arcsin(safe), jnp.sign(x) * (jnp.pi / 2))


def norm(v, axis=0):
    r"""Euclidean norm along ``axis`` with derivative 0 at :math:`v = 0`."""
    sq = jnp.sum(v * v, axis=axis)
    nz = sq > 0
    return jnp.where(nz, jnp.sqrt(jnp.where(nz, sq, 1.0)), 0.0)
