"""The disturbance contracts: :class:`Disturbance` (data) and :class:`DisturbanceKind` (a kind of
``[disturbance]`` section)."""

from __future__ import annotations

from typing import Any, ClassVar

import jax

from .._schema import Field
from ._stage import Stage, required


class Disturbance:
    r"""An external disturbance :math:`d(t)` ``(6, *batch)`` (m/s², rad/s²): a pytree (its
    arrays are leaves) with memory carried through the rollout. Required: :meth:`__call__`;
    :meth:`init` and :meth:`advance` default to no memory."""

    def init(self, dtype, batch: tuple[int, ...]) -> Any:
        return ()

    def __call__(self, t: jax.Array, state: Any = ()) -> jax.Array:
        """The disturbance at time ``t`` (evaluated at the integrator's stages)."""
        raise NotImplementedError

    def advance(self, state: Any, k: jax.Array, dt: float) -> Any:
        """Its memory after sample ``k``."""
        return ()


class DisturbanceKind(Stage):
    """A kind of ``[disturbance]`` section (``kind = "..."``): its schema ``fields`` /
    ``field_defaults`` and :meth:`build`, which makes the :class:`Disturbance` of a validated
    section. The kinds are registered objects like the other stages; the disturbances they build
    are data (pytrees), changed per scenario by the scenario families."""

    REQUIRED = ("name", "build")

    fields: ClassVar[dict[str, Field]] = {}
    field_defaults: ClassVar[dict[str, Any]] = {}

    @required
    def build(self, section: dict, arr: Any) -> Disturbance:
        """The disturbance of a validated section (``kind`` removed); ``arr`` makes an array of the
        simulation dtype."""
        raise NotImplementedError
