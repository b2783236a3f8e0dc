"""The contracts of a sliding-mode controller's parts: :class:`Surface` and :class:`SwitchingLaw`."""

from __future__ import annotations

from typing import Any, ClassVar

import jax

from ._stage import Stage, required


class Surface(Stage):
    r"""A sliding surface on one group of three channels (arrays ``(3, *batch)``), with its own
    gains ``GAINS`` (name -> :class:`~jaxsmc.control.gains.GainSpec`).

    ``e`` is measured minus reference, ``de`` its rate, ``gains`` the
    :class:`~jaxsmc.control.gains.Gains` of the group's channels.
    """

    REQUIRED = ("name", "GAINS", "init", "__call__")

    GAINS: ClassVar[dict] = {}

    @required
    def init(self, e: jax.Array, de: jax.Array, gains: Any) -> Any:
        """Its memory at :math:`t = 0` (``()`` for a surface without memory)."""
        raise NotImplementedError

    @required
    def __call__(self, e: jax.Array, de: jax.Array, state: Any, gains: Any, ops: Any) -> tuple:
        r"""``(S, acc_corr, dstate)``: the sliding variable :math:`S`, the correction added to
        the nominal acceleration (:math:`a_{eq} = \text{nominal} + \text{acc\_corr}`, so that
        :math:`\dot S = 0` on the nominal model) and the time derivative of its memory."""
        raise NotImplementedError


class SwitchingLaw(Stage):
    r"""A switching law on one group of three channels, with its own gains ``GAINS``.

    Optional: ``ADAPTIVE`` (default False): its memory has an adaptive gain ``st.zeta1``
    ``(3, *batch)``, which the cascade logs and the metrics report (``zeta1_end``).
    """

    REQUIRED = ("name", "GAINS", "init", "output", "deriv")

    GAINS: ClassVar[dict] = {}
    ADAPTIVE: ClassVar[bool] = False

    @required
    def init(self, gains: Any) -> Any:
        """Its memory (a pytree of ``(3, *batch)`` arrays)."""
        raise NotImplementedError

    @required
    def output(self, S: jax.Array, st: Any, gains: Any, ops: Any) -> jax.Array:
        r""":math:`u_{sw}` ``(3, *batch)``, an acceleration (m/s², rad/s²)."""
        raise NotImplementedError

    @required
    def deriv(self, S: jax.Array, st: Any, gains: Any, ops: Any) -> Any:
        """The time derivative of its memory (the pytree of :meth:`init`)."""
        raise NotImplementedError

    def windup(self, dst: Any, saturated: jax.Array, excess: jax.Array, backcalc: float | None) -> Any:
        r"""Its memory derivative while the actuator saturates (``saturated (3, *batch)``, the
        realised minus commanded acceleration ``excess``): an adaptive law stops growing
        :math:`\zeta_1`; ``backcalc`` (a time constant, s, or None) feeds ``excess`` back to an
        integral term. By default the derivative unchanged."""
        return dst
