"""The adjoint contract, :class:`Adjoint`."""

from __future__ import annotations

from .actuator import Actuator
from .plant import Plant


class Adjoint:
    """How a rollout is differentiated; it runs the rollout's loop and changes no value."""

    def plant_rhs(self, plant: Plant):
        """The plant right-hand side this adjoint differentiates."""
        return plant.rhs

    def actuator(self, act: Actuator) -> Actuator:
        """The actuator this adjoint differentiates."""
        return act

    def scan(self, step, carry, n: int, *, store: bool, decimate: int):
        """The loop ``step(carry, k) -> (carry, log)`` over ``k = 0 .. n-1``; returns the final
        carry and the stacked logs of every ``decimate``-th sample (None unless ``store``)."""
        raise NotImplementedError
