"""A plug-in switching law without adaptive gains: super-twisting with fixed gains k1, k2,

.. math:: u_{sw} = -k_1 |S|^{1/2}\\mathrm{sign}(S) + v, \\qquad \\dot v = -k_2\\,\\mathrm{sign}(S).
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxsmc import registry
from jaxsmc._schema import pos
from jaxsmc.contracts import SwitchingLaw
from jaxsmc.control.gains import GainSpec


class FixedSTState(NamedTuple):
    v: jax.Array


class FixedSuperTwisting(SwitchingLaw):
    name = "fixed_st"
    GAINS = {
        "k1_fst": GainSpec(pos(6), (0.1, 100.0), 5.0, doc="k1, the proportional term"),
        "k2_fst": GainSpec(pos(6), (0.1, 100.0), 2.0, doc="k2, the integral term"),
    }

    @staticmethod
    def init(gains):
        return FixedSTState(v=jnp.zeros_like(gains.k1_fst))

    @staticmethod
    def output(S, st, gains, ops):
        return -gains.k1_fst * ops.sig(S, 0.5) + st.v

    @staticmethod
    def deriv(S, st, gains, ops):
        return FixedSTState(v=-gains.k2_fst * ops.sign(S))


registry.register_switching(FixedSuperTwisting(), replace=True)
