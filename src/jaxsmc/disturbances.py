r"""External disturbances :math:`d(t) = (d_x, d_y, d_z, d_\phi, d_\theta, d_\psi)` (m/s², rad/s²).

A disturbance is a pytree with ``__call__(t) -> (6, *batch)``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ._pytree import pytree_dataclass


@pytree_dataclass
class Sine:
    r"""The paper's disturbance scaled: :math:`d_i(t) = A\sin(\omega t)` on all six channels.

    amplitude A (m/s², rad/s²), omega ω (rad/s). The paper preset has A = 1, ω = 1.
    """

    amplitude: jax.Array
    omega: jax.Array

    def __call__(self, t):
        v = self.amplitude * jnp.sin(self.omega * t)
        return jnp.broadcast_to(v, (6,) + jnp.shape(v))
