r"""Sliding surfaces, one per class, each acting on a group of channels (arrays of shape ``(n,)``).

A surface (:class:`jaxsmc.contracts.Surface`) has two pure functions:

* ``init(e, de, gains) -> state``: its memory at :math:`t = 0`;
* ``__call__(e, de, state, gains, ops) -> (S, acc_corr, dstate)``: the sliding variable :math:`S`, the
  correction added to the nominal acceleration in the equivalent control
  (:math:`a_{eq} = \text{nominal} + \text{acc\_corr}`, chosen so that :math:`\dot S = 0` on the
  nominal model), and the time derivative of its memory (integrated by the controller).

``e`` is measured minus reference, ``de`` its time derivative, ``gains`` a
:class:`~jaxsmc.control.gains.Gains` sliced to the group's channels, ``ops`` the group's
:class:`~jaxsmc.control.surrogates.Ops` (sign and fractional powers, exact or with surrogate
derivatives). Each surface owns its gains, a table ``GAINS`` of
:class:`~jaxsmc.control.gains.GainSpec`. A new surface is a class with ``name``, ``GAINS`` and these
two methods, registered with :func:`jaxsmc.registry.register_surface` (``docs/architecture.md``).
"""

from __future__ import annotations

import jax.numpy as jnp

from .. import registry
from .._math import spow
from .._schema import UNIT6, pos
from ..contracts import Surface
from .gains import GainSpec
from .surrogates import EXACT


class ITSMC(Surface):
    r"""Integral terminal surface (proposed), eqs. (5), (7), (9), (10):

    .. math::
        S = \dot e + I, \qquad
        \dot I = \lambda_1\,\mathrm{sig}(e)^{\gamma_1} + \lambda_2\,\mathrm{sig}(\dot e)^{\gamma_2},
        \qquad I(0) = -\dot e(0)

    so that :math:`S(0) = 0`; :math:`a_{eq} = \text{nominal} - (\lambda_1\,\mathrm{sig}(e)^{\gamma_1}
    + \lambda_2\,\mathrm{sig}(\dot e)^{\gamma_2})`. The paper's :math:`|e|^\gamma \mathrm{sig}(e)` is
    read as :math:`\mathrm{sig}(e)^\gamma`.
    """

    name = "itsmc"
    GAINS = {
        "lam1": GainSpec(pos(6), (1.0, 2000.0), doc=r"\lambda_1, eq. (5)"),
        "lam2": GainSpec(pos(6), (0.5, 500.0), doc=r"\lambda_2, eq. (5)"),
        "gam1": GainSpec(UNIT6, (0.05, 0.99), doc=r"\gamma_1 \in (0, 1), eq. (5)"),
        "gam2": GainSpec(UNIT6, (0.05, 0.99), doc=r"\gamma_2 \in (0, 1), eq. (5)"),
    }

    @staticmethod
    def init(e, de, gains):
        return -de

    def __call__(self, e, de, I, gains, ops=EXACT):
        dI = gains.lam1 * ops.sig(e, gains.gam1) + gains.lam2 * ops.sig(de, gains.gam2)
        return de + I, -dI, dI


class LSMC(Surface):
    r"""Linear surface: :math:`S = \dot e + \rho e`, :math:`a_{eq} = \text{nominal} - \rho\dot e`.
    No memory."""

    name = "lsmc"
    GAINS = {"rho": GainSpec(pos(6), (0.1, 1000.0), doc=r"\rho, slope of the linear surface")}

    @staticmethod
    def init(e, de, gains):
        return ()

    def __call__(self, e, de, state, gains, ops=EXACT):
        return de + gains.rho * e, -gains.rho * de, ()


class TSMC(Surface):
    r"""Terminal surface: :math:`S = \dot e + \beta\,\mathrm{sig}(e)^\lambda`,

    .. math::
        a_{eq} = \text{nominal} - \beta\lambda\,\max(|e|, e_{floor})^{\lambda-1}\,\dot e

    with the guard :math:`e_{floor}` (reading) against the singularity of :math:`|e|^{\lambda-1}` at 0.
    No memory. Uses ``gains.beta``, ``gains.lam_t`` (λ) and ``gains.e_floor``.
    """

    name = "tsmc"
    GAINS = {
        "beta": GainSpec(pos(6), (0.1, 500.0), doc=r"\beta, terminal surface gain"),
        "lam_t": GainSpec(UNIT6, (0.05, 0.99), doc=r"\lambda \in (0, 1), terminal exponent"),
        "e_floor": GainSpec(pos(6), None, doc="singularity guard e_floor (reading)"),
    }

    @staticmethod
    def init(e, de, gains):
        return ()

    def __call__(self, e, de, state, gains, ops=EXACT):
        S = de + gains.beta * ops.sig(e, gains.lam_t)
        slope = gains.beta * gains.lam_t * spow(jnp.maximum(jnp.abs(e), gains.e_floor), gains.lam_t - 1.0)
        return S, -slope * de, ()


for _surface in (ITSMC(), LSMC(), TSMC()):
    registry.register_surface(_surface)

SURFACES = registry.SURFACES
"""Registered surfaces by name (the registry's table: plug-ins appear here too)."""
