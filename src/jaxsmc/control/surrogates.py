r"""Nonlinearities of the sliding-mode laws, in three differentiation modes.

``sign`` has zero derivative, :math:`|x|^\gamma` and :math:`\sqrt{|S|}` infinite or undefined ones
at 0, so gradients of the exact closed loop say little about the gains. An :class:`Ops` (static, in
the config) chooses what rollouts use:

* ``exact`` (default, and always for evaluation): the laws as written; derivatives are the exact
  ones where they exist and 0 where they do not (:mod:`jaxsmc._math`).
* ``ste`` (straight-through): the forward pass is exact, the derivative is that of a smooth
  surrogate: :math:`\mathrm{sign}(s) \to \tanh(s/\varphi)`, so
  :math:`\partial\,\mathrm{sign}(s) = \varphi^{-1}\,\mathrm{sech}^2(s/\varphi)`; and
  :math:`\mathrm{sig}(x)^\gamma \to x\,(x^2 + \delta^2)^{(\gamma-1)/2}` (derivative in x and in γ).
* limits (:meth:`Ops.clip`, used by the tilt and thrust limits and the rotor allocation): exact,
  or in ``ste`` the derivative of the soft clip
  :math:`\ell + w\,\mathrm{softplus}((x-\ell)/w) - w\,\mathrm{softplus}((x-h)/w)`,
  :math:`w` = ``clip_share`` :math:`\cdot(h - \ell)`, which is nonzero past the limits, so a
  gradient sees them;
* ``smooth``: the surrogates replace the laws in the forward pass too (a boundary-layer controller);
  its gradients are exact derivatives of a smooth function, which finite differences confirm.

``phi`` and ``delta`` are per channel (x, y, z, φ, θ, ψ). Defaults: φ = 0.01 on the position and
0.2 on the attitude channels, δ = 0.01: above the discrete-time chattering amplitude of the paper
run, where after 5 s max |S| is 1.6e-3 (x, y), 4e-5 (z) and 0.08 (φ, θ, ψ), and max |e| is 1e-5 to
1.8e-3 (measured with ``jaxsmc simulate``; see docs).
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp

from .. import _math

MODES = ("exact", "ste", "smooth")
DEFAULT_PHI = (0.01, 0.01, 0.01, 0.2, 0.2, 0.2)
DEFAULT_DELTA = (0.01,) * 6


def _smooth_sign(x, phi):
    return jnp.tanh(x / phi)


def _smooth_sig(x, a, delta):
    return x * jnp.exp(0.5 * (a - 1.0) * jnp.log(x * x + delta * delta))


def _smooth_clip(x, lo, hi, w):
    return lo + w * (jax.nn.softplus((x - lo) / w) - jax.nn.softplus((x - hi) / w))


@jax.custom_jvp
def _ste_clip(x, lo, hi, w):
    return jnp.clip(x, lo, hi)


@_ste_clip.defjvp
def _ste_clip_jvp(primals, tangents):
    x, lo, hi, w = primals
    dx, dlo, dhi, _ = tangents
    a, b = jax.nn.sigmoid((x - lo) / w), jax.nn.sigmoid((x - hi) / w)
    return jnp.clip(x, lo, hi), (a - b) * dx + (1.0 - a) * dlo + b * dhi


@jax.custom_jvp
def _ste_sign(x, phi):
    return jnp.sign(x)


@_ste_sign.defjvp
def _ste_sign_jvp(primals, tangents):
    x, phi = primals
    dx, _ = tangents
    th = jnp.tanh(x / phi)
    return jnp.sign(x), (1.0 - th * th) / phi * dx


@jax.custom_jvp
def _ste_sig(x, a, delta):
    return _math.sig(x, a)


@_ste_sig.defjvp
def _ste_sig_jvp(primals, tangents):
    x, a, delta = primals
    dx, da, _ = tangents
    _, dy = jax.jvp(lambda x_, a_: _smooth_sig(x_, a_, delta), (x, a), (dx, da))
    return _math.sig(x, a), dy


def _col(v, like):
    """A per-channel constant tuple as an array broadcasting against ``like`` (n, *batch)."""
    a = jnp.asarray(v, like.dtype)
    return a.reshape(a.shape + (1,) * (like.ndim - 1))


@dataclasses.dataclass(frozen=True)
class Ops:
    """Static choice of nonlinearities; ``lo:hi`` selects the channels of the group in use."""

    mode: str = "exact"
    phi: tuple = DEFAULT_PHI
    delta: tuple = DEFAULT_DELTA
    clip_share: float = 0.05

    def group(self, lo: int, hi: int) -> Ops:
        return dataclasses.replace(self, phi=self.phi[lo:hi], delta=self.delta[lo:hi])

    def sign(self, x):
        if self.mode == "exact":
            return jnp.sign(x)
        phi = _col(self.phi, x)
        return _smooth_sign(x, phi) if self.mode == "smooth" else _ste_sign(x, jnp.broadcast_to(phi, x.shape))

    def sig(self, x, a):
        if self.mode == "exact":
            return _math.sig(x, a)
        delta = jnp.broadcast_to(_col(self.delta, x), x.shape)
        a = jnp.broadcast_to(a, x.shape)
        return _smooth_sig(x, a, delta) if self.mode == "smooth" else _ste_sig(x, a, delta)

    def clip(self, x, lo, hi):
        r""":math:`\mathrm{clip}(x, \ell, h)` (broadcasting); see the module for the surrogate."""
        if self.mode == "exact":
            return jnp.clip(x, lo, hi)
        x, lo, hi = jnp.broadcast_arrays(x, lo, hi)
        w = self.clip_share * (hi - lo)
        w = jnp.where(jnp.isfinite(w) & (w > 0), w, 1.0)
        return _smooth_clip(x, lo, hi, w) if self.mode == "smooth" else _ste_clip(x, lo, hi, w)


EXACT = Ops()


@functools.cache
def make(mode: str, phi: tuple = DEFAULT_PHI, delta: tuple = DEFAULT_DELTA) -> Ops:
    if mode not in MODES:
        raise ValueError(f"unknown differentiation mode {mode!r}; known: {', '.join(MODES)}")
    return Ops(mode, tuple(phi), tuple(delta))
