r"""Adaptive super-twisting switching law, eqs. (11)–(14), per channel (arrays of shape ``(n,)``).

.. math::
    u_{sw} = -\zeta_1 |S|^{1/2}\,\mathrm{sign}(S) + v, \qquad \dot v = -\zeta_2\,\mathrm{sign}(S),
    \qquad \zeta_2 = 2\tau\zeta_1

.. math::
    \dot\zeta_1 = \begin{cases} \varepsilon\sqrt{\vartheta/2}\;\mathrm{sign}(|S| - \mu) & \zeta_1 > \zeta_m \\
                                \eta & \text{otherwise} \end{cases}

with :math:`\zeta_1(0)` = ``gains.zeta1_0`` and :math:`v(0) = 0`. :math:`u_{sw}` is an acceleration
(m/s² or rad/s²); the cascade scales it by :math:`m` or :math:`1/f_i`.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from .. import registry
from .._schema import nonneg, pos
from ..contracts import SwitchingLaw
from .gains import GainSpec
from .surrogates import EXACT


class STState(NamedTuple):
    """Memory of the law: integral term ``v`` and adaptive gain ``zeta1``, each ``(n,)``."""

    v: jax.Array
    zeta1: jax.Array


class AdaptiveSuperTwisting(SwitchingLaw):
    """Pure functions ``init``, ``output`` and ``deriv`` of the adaptive super-twisting law."""

    name = "adaptive_st"
    ADAPTIVE = True
    GAINS = {
        "eps": GainSpec(pos(6), (0.1, 300.0), doc=r"\varepsilon, eqs. (13)-(14)"),
        "vartheta": GainSpec(pos(6), None, doc=r"\vartheta, eqs. (13)-(14)"),
        "mu": GainSpec(pos(6), (1e-3, 1.0), doc=r"\mu, boundary of the adaptation"),
        "zetam": GainSpec(nonneg(6), (1e-3, 50.0), doc=r"\zeta_m, floor of \zeta_1"),
        "eta": GainSpec(pos(6), (1e-3, 100.0), doc=r"\eta, growth rate below the floor"),
        "tau": GainSpec(pos(6), (0.05, 20.0), doc=r"\tau, \zeta_2 = 2\tau\zeta_1"),
        "zeta1_0": GainSpec(nonneg(6), (1e-4, 20.0), doc=r"\zeta_1(0)"),
    }

    @staticmethod
    def init(gains) -> STState:
        return STState(v=jnp.zeros_like(gains.zeta1_0), zeta1=gains.zeta1_0)

    @staticmethod
    def output(S, st: STState, gains, ops=EXACT):
        return -st.zeta1 * ops.sig(S, 0.5) + st.v

    @staticmethod
    def windup(dst: STState, saturated, excess, backcalc) -> STState:
        r"""While the actuator saturates, :math:`\zeta_1` does not grow; with back-calculation
        (time constant ``backcalc``, s) the excess feeds :math:`\dot v`."""
        dst = dst._replace(zeta1=jnp.where(saturated, jnp.minimum(dst.zeta1, 0.0), dst.zeta1))
        if backcalc is not None:
            dst = dst._replace(v=dst.v + excess / backcalc)
        return dst

    @staticmethod
    def deriv(S, st: STState, gains, ops=EXACT) -> STState:
        zeta2 = 2.0 * gains.tau * st.zeta1
        dv = -zeta2 * ops.sign(S)
        adapt = gains.eps * jnp.sqrt(gains.vartheta / 2.0) * ops.sign(jnp.abs(S) - gains.mu)
        dzeta1 = jnp.where(st.zeta1 > gains.zetam, adapt, gains.eta)
        return STState(v=dv, zeta1=dzeta1)


class ProjectedAdaptiveSuperTwisting(AdaptiveSuperTwisting):
    r"""The adaptive super-twisting law with the gain projected onto :math:`\zeta_1 \le
    \zeta_{1,max}` (``gains.zeta1_max``): eqs. (11)-(14), then

    .. math::
        \dot\zeta_1 \leftarrow \begin{cases} 0 & \zeta_1 \ge \zeta_{1,max}
        \text{ and } \dot\zeta_1 > 0 \\ \dot\zeta_1 & \text{otherwise,} \end{cases}

    the parameter projection of adaptive control (Ioannou and Sun, *Robust Adaptive Control*,
    1996, sec. 4.11.3 and 8.5.3). Under motor lag the sliding variable cannot enter the boundary
    layer :math:`|S| < \mu`, so eq. (13) raises :math:`\zeta_1` for as long as the flight lasts,
    and a larger :math:`\zeta_1` widens the lag's limit cycle; the bound stops that, and below it
    the law is the paper's. ``zeta1_max`` must exceed the floor :math:`\zeta_m`."""

    name = "adaptive_st_proj"
    GAINS = {
        **AdaptiveSuperTwisting.GAINS,
        "zeta1_max": GainSpec(
            pos(6), (0.05, 500.0), default=10.0, doc=r"\zeta_{1,max}, projection bound of \zeta_1"
        ),
    }

    @staticmethod
    def deriv(S, st: STState, gains, ops=EXACT) -> STState:
        d = AdaptiveSuperTwisting.deriv(S, st, gains, ops)
        capped = (st.zeta1 >= gains.zeta1_max) & (d.zeta1 > 0)
        return d._replace(zeta1=jnp.where(capped, jnp.zeros_like(d.zeta1), d.zeta1))


registry.register_switching(AdaptiveSuperTwisting())
registry.register_switching(ProjectedAdaptiveSuperTwisting())

SWITCHING = registry.SWITCHING
"""Registered switching laws by name (the registry's table)."""
