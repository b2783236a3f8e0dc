r"""Elementary nonlinearities of sliding-mode laws, exact in value and with finite derivatives.

All are the exact functions in the forward pass. Where the true derivative is infinite or undefined
(:math:`|x|^a` at 0 for :math:`a<1`, :math:`\arcsin` at ±1, a norm at 0) the derivative used is a
finite subgradient (0), by the "double ``where``" pattern, so reverse-mode gradients of a rollout
never become NaN because a sliding variable hit exactly zero.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
from jax.custom_derivatives import SymbolicZero


def spow(x, a):
    r""":math:`|x|^a` with derivative 0 at :math:`x = 0`."""
    ax = jnp.abs(x)
    nz = ax > 0
    safe = jnp.where(nz, ax, 1.0)
    return jnp.where(nz, jnp.exp(a * jnp.log(safe)), 0.0)  # exp∘log: XLA:CPU's pow is 3x slower


@jax.custom_jvp
def sig(x, a):
    r"""Eq. (6): :math:`\mathrm{sig}(x)^a = |x|^a\,\mathrm{sign}(x)`, with derivative 0 at :math:`x = 0`.

    The derivative rule is written out: :math:`\partial_x = a\,|x|^{a-1}` and
    :math:`\partial_a = \mathrm{sig}(x)^a \ln|x|`, both 0 at :math:`x = 0`, equal to JAX's derivative
    of the expression elsewhere (tested). A gradient's segment re-run stores these two products for
    the backward pass, where JAX's derivative of the expression kept the mask, the sign, the power
    and more (what that saves: docs/performance.md).
    """
    return spow(x, a) * jnp.sign(x)


@functools.partial(sig.defjvp, symbolic_zeros=True)
def _sig_jvp(primals, tangents):
    x, a = primals
    dx, da = tangents
    ax = jnp.abs(x)
    nz = ax > 0
    safe = jnp.where(nz, ax, 1.0)
    log = jnp.log(safe)
    p = jnp.where(nz, jnp.exp(a * log), 0.0)
    y = p * jnp.sign(x)
    # the tangent's terms, only those of nonzero tangents: a zero array started with would be
    # kept for the backward pass as a residual of every call
    terms = []
    if not isinstance(dx, SymbolicZero):
        terms.append(jnp.where(nz, a * p / safe, 0.0) * dx)
    if not isinstance(da, SymbolicZero):
        terms.append((y * log) * da)
    t = functools.reduce(jnp.add, terms) if terms else jnp.zeros_like(y)
    return y, t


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
