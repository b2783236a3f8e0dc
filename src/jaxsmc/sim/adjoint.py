r"""How a rollout is differentiated: an object passed to :func:`jaxsmc.sim.rollout.rollout`, as
diffrax's ``adjoint=``, which runs the rollout's loop (:meth:`Direct.scan`). It changes no value,
only what a derivative of the rollout costs.

* :class:`Direct` (the default): the scan as it is; reverse mode stores every step's
  intermediates (memory grows as the horizon :math:`n`).
* :class:`Checkpointed`: reverse mode by segments of :math:`L` steps, each under
  ``jax.checkpoint``: the forward pass keeps the :math:`n/L` carries at segment starts, the
  backward pass re-runs one segment at a time; memory grows as :math:`\sqrt n` for
  :math:`L \approx \sqrt n`, for one more forward pass. Metrics-only rollouts (``store=False``).
* :class:`ForwardMode`: for ``jax.jvp`` / ``jax.jacfwd`` sensitivities: hand-written backward
  passes (custom VJPs) are off, since forward mode cannot go through them.

``hand_vjp`` (``Direct`` and ``Checkpointed``): reverse mode through the stages' hand-written
backward passes where they have one (the quadrotor's eq. 1, :mod:`jaxsmc._xla.quadrotor_vjp`; the
rotors' sequential desaturation, :mod:`jaxsmc._xla.desaturation_vjp`); off, JAX differentiates
the plain functions. Values are the same either way.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp

from ..contracts import Adjoint


@dataclasses.dataclass(frozen=True, kw_only=True)
class Direct(Adjoint):
    """No checkpointing; reverse mode through hand-written VJPs where they exist."""

    hand_vjp: bool = True

    segment: int | None = None

    def plant_rhs(self, plant):
        """The plant's right-hand side this adjoint differentiates."""
        return plant.vjp_rhs if self.hand_vjp else plant.rhs

    def actuator(self, act):
        """The actuator this adjoint differentiates: its ``with_hand_vjp(on)`` variant (on or off
        as ``hand_vjp``; the actuator itself where it has no hand-written backward pass)."""
        return act.with_hand_vjp(self.hand_vjp)

    def scan(self, step, carry, n: int, *, store: bool, decimate: int):
        """The rollout's loop: ``step(carry, k) -> (carry, log)`` over the samples ``k = 0 .. n-1``
        in one ``lax.scan``, logging every ``decimate``-th sample (the others advance the carry in
        a ``fori_loop``). Returns the final carry and the stacked logs (None unless ``store``)."""
        ks = jnp.arange(0, n, decimate, dtype=jnp.int32)

        def body(c, k0):
            c, log = step(c, k0)
            if decimate > 1:
                c = jax.lax.fori_loop(1, decimate, lambda i, cc: step(cc, k0 + i)[0], c)
            return c, (log if store else None)

        return jax.lax.scan(body, carry, ks)


@dataclasses.dataclass(frozen=True, kw_only=True)
class Checkpointed(Direct):
    """Reverse mode by checkpointed segments of ``segment`` steps (0: :func:`segment_length`)."""

    segment: int = 0

    def __post_init__(self):
        if self.segment < 0:
            raise ValueError(
                f"checkpoint segment must be positive (or 0 for the default), got {self.segment}"
            )

    def length(self, n: int) -> int:
        """The segment length for a horizon of ``n`` steps; it must divide ``n``."""
        L = segment_length(n) if self.segment == 0 else self.segment
        if n % L:
            raise ValueError(f"checkpoint segment {L} must divide n_steps={n}")
        return L

    def scan(self, step, carry, n: int, *, store: bool, decimate: int):
        """The rollout's loop by segments of :meth:`length` samples, each a ``lax.scan`` under
        ``jax.checkpoint``, in an outer ``lax.scan``; metrics only (no logs)."""
        if store:
            raise ValueError("checkpointing applies to metrics-only rollouts (store=False)")
        L = self.length(n)
        inner = lambda c, k: (step(c, k)[0], None)  # noqa: E731

        @jax.checkpoint
        def segment(c, k0):
            return jax.lax.scan(inner, c, k0 + jnp.arange(L, dtype=jnp.int32))[0], None

        return jax.lax.scan(segment, carry, jnp.arange(0, n, L, dtype=jnp.int32))


@dataclasses.dataclass(frozen=True, kw_only=True)
class ForwardMode(Direct):
    """For forward-mode derivatives: plain functions only (no custom VJPs)."""

    hand_vjp: bool = False


def checkpointed(segment: int | None):
    """:class:`Checkpointed` with ``segment`` (0: the default length), or :class:`Direct` for None:
    the adjoint of the ``checkpoint=`` option of the batch functions."""
    return Direct() if segment is None else Checkpointed(segment=segment)


def segment_length(n: int) -> int:
    r"""The divisor of ``n`` closest to :math:`\sqrt n`: the default checkpoint segment."""
    divs = [d for d in range(1, n + 1) if n % d == 0]
    return min(divs, key=lambda d: (abs(d - math.sqrt(n)), d))
