"""The actuator contract, :class:`Actuator`."""

from __future__ import annotations

from typing import Any, ClassVar

import jax
import numpy as np

from .._schema import Field
from ._stage import Stage, required


class Actuator(Stage):
    r"""What turns the controller's command into the plant's input.

    Required: :meth:`init` and :meth:`step`. Optional, with identity defaults: :meth:`prepare`,
    :meth:`feed`, :meth:`realize`, :meth:`prepare_realized`, :meth:`thrust_range`,
    :meth:`with_hand_vjp`; the ``[actuator]`` section: ``fields``, ``field_defaults``,
    :meth:`validate`, :meth:`from_config` and :meth:`build_params`.
    """

    REQUIRED = ("name", "init", "step")

    fields: ClassVar[dict[str, Field]] = {}
    field_defaults: ClassVar[dict[str, Any]] = {}

    @required
    def init(self, u: jax.Array, params: Any) -> Any:
        """Its memory at :math:`t = 0` given the first command ``u (m, *batch)``."""
        raise NotImplementedError

    @required
    def step(
        self, state: Any, cmd: Any, params: Any, h: float, ops: Any = None
    ) -> tuple[jax.Array, Any, dict]:
        """``(u_plant (m, *batch), next state, info)``: the plant input held over the next plant
        step of ``h`` seconds, the next memory and a dict of named arrays logged with the
        trajectory (rotor speeds; a boolean ``saturated`` is counted by the metrics). ``cmd`` is
        what :meth:`prepare` made of the controller's command."""
        raise NotImplementedError

    def prepare(self, u: jax.Array, params: Any, ops: Any = None) -> Any:
        """What the actuator makes of a command, once per controller sample (the rotors:
        allocation, desaturation and speed commands); the command itself by default."""
        return u

    def realize(self, u: jax.Array, params: Any, ops: Any = None) -> jax.Array:
        """The input ``(m, *batch)`` a held command settles to, with the actuator's limits (no
        lag): what a saturation-aware controller compares its command with."""
        return u

    def prepare_realized(self, u: jax.Array, params: Any, ops: Any = None) -> tuple[Any, jax.Array]:
        """:meth:`prepare` and :meth:`realize` of one command (an actuator overrides it to share
        one allocation)."""
        return self.prepare(u, params, ops), self.realize(u, params, ops)

    def feed(self, plant_params: Any, info: dict) -> Any:
        r"""The plant parameters over the step given the step's ``info`` (the rotors set
        :math:`\Omega_r` of eq. 1); unchanged by default."""
        return plant_params

    def thrust_range(self, params: Any) -> tuple[Any, Any]:
        """The collective thrust ``(lo, hi)`` (N) the actuator can give; ``(0, inf)`` by default."""
        return 0.0, np.inf

    def with_hand_vjp(self, on: bool = True) -> Actuator:
        """The same actuator differentiated through its hand-written backward passes (``on``) or
        JAX's own derivatives; itself when it has none."""
        return self

    def validate(self, section: dict, raw: dict) -> None:
        """Cross-field checks of a ``[actuator]`` section (``raw``: the whole validated config);
        raises :class:`~jaxsmc._schema.ConfigError`."""

    def from_config(self, section: dict) -> Actuator:
        """The static instance a validated ``[actuator]`` section asks for (itself by default)."""
        return self

    def build_params(self, section: dict, dtype) -> Any:
        """The ``actuator_params`` pytree of a validated section (default: none, ``()``)."""
        return ()
