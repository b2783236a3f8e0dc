r"""External disturbances :math:`d(t) = (d_x, d_y, d_z, d_\phi, d_\theta, d_\psi)` (m/s², rad/s²).

Every disturbance is a pytree (a :class:`jaxsmc.contracts.Disturbance`) with three pure
functions, so stateful ones (coloured noise) carry their memory through the rollout like the
controller does:

* ``init(dtype, batch) -> state``;
* ``__call__(t, state) -> d`` of shape ``(6, *batch)`` (evaluated at the integrator's stages);
* ``advance(state, k, dt) -> state`` after sample :math:`k`.

Array fields carry trailing batch axes (none for one scenario).

A config's ``[disturbance]`` section chooses a registered kind (a
:class:`jaxsmc.contracts.DisturbanceKind`, ``kind = "sine"`` by default), which builds the
disturbance from the section's fields; a scenario family that draws disturbances replaces it
with its draws (:func:`jaxsmc.batch.scenarios.apply`).
A new kind is registered with :func:`jaxsmc.registry.register_disturbance`.
"""

from __future__ import annotations

from typing import Any

import jax.numpy as jnp

from .. import registry
from .._pytree import Array, pytree_dataclass
from .._schema import nonneg
from ..contracts import Disturbance, DisturbanceKind
from . import noise


@pytree_dataclass
class Sine(Disturbance):
    r"""The paper's disturbance, scaled: :math:`d_i(t) = A\sin(\omega t)` on all six channels.

    amplitude A (m/s², rad/s²), omega ω (rad/s). The paper preset has A = 1, ω = 1.
    """

    amplitude: Array
    omega: Array

    def __call__(self, t, state=()):
        v = self.amplitude * jnp.sin(self.omega * t)
        return jnp.broadcast_to(v, (6,) + jnp.shape(v))


class SineKind(DisturbanceKind):
    """``[disturbance] kind = "sine"``, the default: :class:`Sine` of ``amplitude`` (m/s², rad/s²)
    and ``omega`` (rad/s)."""

    name = "sine"
    fields = {"amplitude": nonneg(), "omega": nonneg()}

    def build(self, section: dict, arr) -> Sine:
        return Sine(amplitude=arr(section["amplitude"]), omega=arr(section["omega"]))


registry.register_disturbance(SineKind())


@pytree_dataclass
class Sines(Disturbance):
    r"""Per channel a sum of K sinusoids :math:`d_i(t) = \sum_k a_{ik}\sin(\omega_{ik} t + \varphi_{ik})`.

    amp, freq (rad/s), phase (rad): shape ``(6, K, *batch)``. Bounds (Assumption 2):
    :math:`|d_i| \le \sum_k |a_{ik}|` and :math:`|\dot d_i| \le \sum_k |a_{ik}|\omega_{ik}`.
    """

    amp: Array
    freq: Array
    phase: Array

    def __call__(self, t, state=()):
        return jnp.sum(self.amp * jnp.sin(self.freq * t + self.phase), axis=1)


@pytree_dataclass
class Steps(Disturbance):
    r"""Steps :math:`d_i(t) = \sum_j s_{ij}\,H(t - t_{ij})` at times ``time`` (s) of sizes ``size``,
    shape ``(6, J, *batch)``. Breaks Assumption 2 (unbounded :math:`\dot d`) on purpose."""

    time: Array
    size: Array

    def __call__(self, t, state=()):
        return jnp.sum(jnp.where(t >= self.time, self.size, 0.0), axis=1)


@pytree_dataclass
class Gust(Disturbance):
    r"""Wind gusts on the translational channels: white noise through a first-order Dryden-style
    shaping filter :math:`H(s) = \sigma\sqrt{2\tau}/(1 + \tau s)`, :math:`\tau = L/V`, sampled exactly
    at the controller rate and held over each step (zero-order hold):

    .. math::
        g_{k+1} = a\,g_k + \sigma\sqrt{1-a^2}\,n_k, \qquad a = e^{-\Delta t/\tau},
        \qquad g_0 \sim \mathcal N(0, \sigma^2)

    a stationary Gauss–Markov process of standard deviation σ (m/s², acceleration applied to
    x, y, z) and correlation time τ (s). sigma ``(3, *batch)``, tau ``batch``, seed ``batch`` (uint32).
    """

    sigma: Array
    tau: Array
    seed: Array

    def init(self, dtype, batch):
        return self.sigma * noise.normal(self.seed, 0, 3, dtype, stream=1)

    def __call__(self, t, state):
        g = state
        return jnp.concatenate([g, jnp.zeros((3,) + g.shape[1:], g.dtype)])

    def advance(self, state, k, dt):
        a = jnp.exp(-dt / self.tau)
        n = noise.normal(self.seed, k + 1, 3, state.dtype, stream=1)
        return a * state + self.sigma * jnp.sqrt(1.0 - a * a) * n


@pytree_dataclass
class Sum(Disturbance):
    """The sum of several disturbances (a tuple ``parts``); its state is the tuple of their states."""

    parts: tuple

    def init(self, dtype, batch):
        return tuple(p.init(dtype, batch) for p in self.parts)

    def __call__(self, t, state):
        ds = [p(t, s) for p, s in zip(self.parts, state)]
        batch = jnp.broadcast_shapes(*(d.shape for d in ds))
        return sum(jnp.broadcast_to(d, batch) for d in ds)

    def advance(self, state, k, dt):
        return tuple(p.advance(s, k, dt) for p, s in zip(self.parts, state))


@pytree_dataclass
class MeasurementNoise:
    """Gaussian noise on what the controller sees: std ``(n, *batch)`` (the units of what the plant
    exposes to sensing, ``n`` its size: 12 for the quadrotor), seed ``batch``."""

    std: Array
    seed: Array

    def __call__(self, x, k):
        return x + self.std * noise.normal(self.seed, k, x.shape[0], x.dtype, stream=2)


@pytree_dataclass
class Scaled(Disturbance):
    r"""A disturbance scaled per channel: :math:`d_i(t) = k_i\,d^{inner}_i(t)` with ``gain (6, ...)``
    (an airframe's scale of a scenario family's magnitudes, :mod:`jaxsmc.batch.scenarios`)."""

    inner: Any
    gain: Array

    def init(self, dtype, batch):
        return self.inner.init(dtype, batch)

    def __call__(self, t, state=()):
        d = self.inner(t, state)
        return d * self.gain.reshape(self.gain.shape + (1,) * (d.ndim - self.gain.ndim))

    def advance(self, state, k, dt):
        return self.inner.advance(state, k, dt)
