"""The controller contract, :class:`Controller`, and what its step returns, :class:`ControlOutput`."""

from __future__ import annotations

from typing import Any, ClassVar, NamedTuple

import jax

from .._schema import Field
from ._stage import Stage, required


class ControlOutput(NamedTuple):
    """What a controller's :meth:`Controller.step` returns.

    * ``u``: the command handed to the actuator ``(m, *batch)``;
    * ``state``: the controller's next memory (a pytree);
    * ``signals``: named arrays ``(k, *batch)``, at least ``"e"``, the six tracking errors
      :math:`(x, y, z, \\phi, \\theta, \\psi)` ``(6, *batch)``;
    * ``actuator_cmd``: the actuator's command the controller already prepared from ``u``
      (:meth:`Actuator.prepare`, one allocation shared with its realised input), or None, and
      the rollout prepares it.
    """

    u: jax.Array
    state: Any
    signals: dict
    actuator_cmd: Any = None


class Controller(Stage):
    r"""A controller, in the ``init`` / ``step`` style of brax and MJX::

        params = ctrl.params(cfg)
        cs = ctrl.init(y0, t0, ref, params, ops)
        out = ctrl.step(cs, y, t, ref, params, dt, ops)   # ControlOutput

    ``y`` is what the controller sees of the plant (:meth:`Plant.observe` plus noise). Required:
    :meth:`gain_specs`, :meth:`from_config`, :meth:`params`, :meth:`init`, :meth:`step`. Optional:
    ``logged`` (signals kept in a stored trajectory; ``("e",)``), ``surface`` (the name of its
    sliding surface; None), :meth:`adaptive_gains` (none),
    the ``[controller]`` section's ``fields``, ``field_defaults``, :meth:`choices` and
    :meth:`validate`; its own parameters (``PARAMS``, none), leaves that a tuning changes like the
    gains but that are not gains of the channels (the sliding-mode cascade's command-filter
    :math:`\omega_n`): ``[controller]`` fields that :meth:`build_params` makes into a pytree
    (``Config.controller_leaves``).
    """

    REQUIRED = ("name", "gain_specs", "from_config", "params", "init", "step")

    fields: ClassVar[dict[str, Field]] = {}
    field_defaults: ClassVar[dict[str, Any]] = {}
    PARAMS: ClassVar[dict] = {}
    """Its own parameters: ``[controller]`` field name -> :class:`~jaxsmc.control.gains.GainSpec`
    (``bounds`` None: not tuned)."""

    def build_params(self, section: dict, dtype) -> Any:
        """The pytree of its ``PARAMS`` from a validated ``[controller]`` section (default: none,
        ``()``); a dataclass whose fields are the ``PARAMS`` names."""
        return ()

    @property
    def logged(self) -> tuple[str, ...]:
        """The signals kept in a stored trajectory (at least ``"e"``)."""
        return ("e",)

    @property
    def surface(self) -> str | None:
        """The name of its sliding surface (None for a controller without one)."""
        return None

    @required
    def gain_specs(self, section: dict) -> dict:
        """The ``[gains]`` table (name -> :class:`~jaxsmc.control.gains.GainSpec`) for a validated
        ``[controller]`` section."""
        raise NotImplementedError

    @required
    def from_config(self, section: dict) -> Controller:
        """The static instance a validated ``[controller]`` section asks for."""
        raise NotImplementedError

    @required
    def params(self, cfg: Any) -> Any:
        """What the controller knows of ``cfg`` (a pytree: gains, nominal model, limits)."""
        raise NotImplementedError

    @required
    def init(self, y: jax.Array, t: Any, ref: Any, params: Any, ops: Any = None) -> Any:
        """Its memory at time ``t`` for the measurement ``y``."""
        raise NotImplementedError

    @required
    def step(
        self, cs: Any, y: jax.Array, t: Any, ref: Any, params: Any, dt: float, ops: Any = None
    ) -> ControlOutput:
        """One sample of ``dt`` seconds from memory ``cs`` and measurement ``y``."""
        raise NotImplementedError

    def adaptive_gains(self, cs: Any) -> jax.Array | None:
        """The adaptive gains ``(6, *batch)`` the metrics report at the end of a rollout
        (``zeta1_end``), or None for a controller without any (the metrics then have none)."""
        return None

    def choices(self) -> dict[str, tuple[str, ...]]:
        """Choices of its string fields that depend on the registry (surfaces, laws)."""
        return {}

    def validate(self, section: dict, raw: dict) -> None:
        """Cross-field checks of a ``[controller]`` section; raises ``ConfigError``."""
