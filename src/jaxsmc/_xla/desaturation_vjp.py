r"""A hand-written backward pass of the sequential desaturation's core,
:func:`jaxsmc.dynamics.rotors.sequential`.

JAX's own derivative of the scheme keeps about fifty arrays a call for the backward pass (the
tie-splitting weights of every maximum, minimum and clip, the selections of every ``where``), each
written by a kernel of its own in the gradient's segment re-run. The scheme is piecewise smooth and
its derivative on the piece the forward pass took is a short linear map of the cotangents: this
backward pass keeps that map's coefficients, four stacks of at most eight rows (a stack of more
rows does not fuse on XLA:CPU), and applies them. Ties are split as JAX splits them
(:math:`\partial \max(x, y)/\partial x = 1` where :math:`x > y`, :math:`\tfrac12` where
:math:`x = y`), so the derivative is JAX's, tested equal (``tests/test_xla.py``). Forward mode
(``jax.jvp``) cannot go through a custom VJP: the adjoint's ``hand_vjp=False`` selects the plain
function. For finite inputs of one batch shape (the limits may be scalars), as the rotors'
allocation passes them: the backward pass multiplies by masks where JAX's selects, so a NaN input
spreads further than in JAX's.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from ..dynamics.rotors import SPIN
from ..dynamics.rotors import sequential as _plain
from .tactics import sum_to, vary_like


def sequential(mean, d, q, lo, hi, spin=SPIN):
    """:func:`jaxsmc.dynamics.rotors.sequential` with the hand-written backward pass."""
    args = (mean, tuple(d), q, lo, hi)
    T, c, f, alpha = _core(tuple(spin), *vary_like(args, args))
    return list(T), c, f, alpha


@functools.partial(jax.custom_vjp, nondiff_argnums=(0,))
def _core(spin, mean, d, q, lo, hi):
    T, c, f, alpha = _plain(mean, list(d), q, lo, hi, spin)
    return tuple(T), c, f, alpha


def _tie(x, z, y):
    """JAX's weight of ``x`` in ``z = max(x, y)`` or ``min(x, y)``: 1 if ``x`` is the result, 1/2
    if ``y`` is too, else 0."""
    return jnp.where(x == z, jnp.where(y == z, 0.5, 1.0), 0.0)


def _chain(xs, op):
    """``functools.reduce(op, xs)`` and the weight of each ``x`` in it (JAX's derivative)."""
    z, w = xs[0], [1.0]
    for x in xs[1:]:
        nz = op(z, x)
        wz, wx = _tie(z, nz, x), _tie(x, nz, z)
        w = [v * wz for v in w] + [wx]
        z = nz
    return z, w


def _coefficients(spin, mean, d, q, lo, hi):
    r"""The scheme's intermediates (names as in :func:`jaxsmc.dynamics.rotors.sequential`) and the
    coefficients of its derivative on the current piece."""
    d_hi, w_hi = _chain(d, jnp.maximum)
    d_lo, w_lo = _chain(d, jnp.minimum)
    room = hi - lo
    spread = d_hi - d_lo
    over = spread > room
    den = jnp.where(over, spread, 1.0)
    shrink = room / den
    scale = jnp.where(over, shrink, 1.0)
    A, B = lo - d_lo * scale, hi - d_hi * scale
    g1 = jnp.maximum(A, mean)  # jnp.clip(mean, A, B) = min(B, max(A, mean))
    c = jnp.minimum(B, g1)
    P = [c + v * scale for v in d]
    up = [i for i in range(4) if spin[i] > 0]
    down = [i for i in range(4) if spin[i] < 0]
    n_up = len(up)
    pos, w_pos = _chain([hi - P[i] for i in up] + [P[i] - lo for i in down], jnp.minimum)
    neg, w_neg = _chain([P[i] - lo for i in up] + [hi - P[i] for i in down], jnp.minimum)
    size = jnp.abs(q)
    live = size > 0
    safe = jnp.where(live, size, 1.0)
    raising = q > 0
    r = jnp.where(raising, pos, neg) / safe
    h1 = jnp.maximum(0.0, r)
    share = jnp.minimum(1.0, h1)
    alpha = jnp.where(live, share, 1.0)
    k1 = jnp.where(live, _tie(h1, share, 1.0) * _tie(r, h1, 0.0), 0.0)
    # the rotors' weights in the headroom that set the yaw share, with their signs
    W = [None] * 4
    for k, i in enumerate(up + down):  # pos: hi - P (raised), P - lo (lowered); neg the reverse
        sign = -1.0 if k < n_up else 1.0
        W[i] = jnp.where(raising, sign * w_pos[k], -sign * w_neg[k])
    W_hi = jnp.where(raising, sum(w_pos[:n_up]), sum(w_neg[n_up:]))
    W_lo = jnp.where(raising, -sum(w_pos[n_up:]), -sum(w_neg[:n_up]))
    tie_c = _tie(g1, c, B)
    one = jnp.ones_like(mean)
    rows = (
        # the yaw share, its derivative's coefficients, the collective's clip
        [alpha, k1 / safe, k1 * jnp.where(live, -r / safe, 0.0) * jnp.sign(q)]
        + [tie_c * _tie(mean, g1, A), tie_c * _tie(A, g1, mean), _tie(B, c, g1) * one, scale]
        + [jnp.where(over, 1.0, 0.0) * one],
        [w * one for w in W]
        + [W_hi * one, W_lo * one]
        + [jnp.where(over, -shrink / den, 0.0) * one, jnp.where(over, 1.0 / den, 0.0) * one],
        [w * one for w in w_hi + w_lo],
        [*d, q, d_hi, d_lo],
    )
    return tuple(jnp.stack(g) for g in rows)


def _fwd(spin, mean, d, q, lo, hi):
    return _core(spin, mean, d, q, lo, hi), (_coefficients(spin, mean, list(d), q, lo, hi), lo, hi)


def _bwd(spin, res, cts):
    r"""The derivative's linear map applied to the cotangents, from the scheme's end: yaw part
    :math:`s_i\alpha q`, yaw share, headrooms, the collective's clip :math:`[A, B]`, the
    roll/pitch scale, the extremes of :math:`d`."""
    (g1, g2, g3, g4), lo, hi = res
    alpha, k_sel, k_q, k_mean, k_A, k_B, scale, over = jnp.unstack(g1)
    W0, W1, W2, W3, W_hi, W_lo, k_spread, k_room = jnp.unstack(g2)
    w = jnp.unstack(g3)
    d0, d1, d2, d3, q, d_hi, d_lo = jnp.unstack(g4)
    d, W, w_hi, w_lo = (d0, d1, d2, d3), (W0, W1, W2, W3), w[:4], w[4:]
    T_ct, c_ct, f_ct, a_ct = cts
    yaw_ct = sum(s * t for s, t in zip(spin, T_ct))
    a_tot = a_ct + yaw_ct * q
    q_ct = yaw_ct * alpha + a_tot * k_q
    sel_ct = a_tot * k_sel
    P_ct = [t + sel_ct * Wi for t, Wi in zip(T_ct, W)]
    c_tot = c_ct + sum(P_ct)
    A_ct, B_ct = c_tot * k_A, c_tot * k_B
    shrink_ct = over * (sum(t * v for t, v in zip(P_ct, d)) - B_ct * d_hi - A_ct * d_lo + f_ct)
    spread_ct, room_ct = shrink_ct * k_spread, shrink_ct * k_room
    hi_ct = sel_ct * W_hi + B_ct + room_ct
    lo_ct = sel_ct * W_lo + A_ct - room_ct
    hi_d, lo_d = -B_ct * scale + spread_ct, -A_ct * scale - spread_ct
    d_ct = tuple(t * scale + hi_d * a + lo_d * b for t, a, b in zip(P_ct, w_hi, w_lo))
    return c_tot * k_mean, d_ct, q_ct, sum_to(lo_ct, lo), sum_to(hi_ct, hi)


_core.defvjp(_fwd, _bwd)
