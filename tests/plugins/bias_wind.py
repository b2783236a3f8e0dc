"""A plug-in disturbance kind: a constant bias on each channel (a steady wind and a trim error),

.. math:: d_i(t) = b_i \\qquad (m/s^2 \\text{ on } x, y, z;\\ rad/s^2 \\text{ on } \\phi, \\theta, \\psi).
"""

import jax.numpy as jnp

from jaxsmc import registry
from jaxsmc._pytree import Array, pytree_dataclass
from jaxsmc._schema import any_real
from jaxsmc.contracts import Disturbance, DisturbanceKind


@pytree_dataclass
class Bias(Disturbance):
    value: Array  # (6, *batch)

    def __call__(self, t, state=()):
        return self.value + jnp.zeros_like(t)


class BiasKind(DisturbanceKind):
    name = "bias"
    fields = {"value": any_real(6)}
    field_defaults = {"value": [0.0] * 6}

    def build(self, section, arr):
        return Bias(value=arr(section["value"]))


registry.register_disturbance(BiasKind(), replace=True)
