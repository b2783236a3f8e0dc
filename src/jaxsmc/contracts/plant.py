"""The plant contract, :class:`Plant`."""

from __future__ import annotations

from typing import Any, ClassVar

import jax
import jax.numpy as jnp

from .._schema import Field
from ._stage import EQ1_LAYOUT, Stage, required


class Plant(Stage):
    r"""A plant: :math:`\dot x = f(x, u, d, p)`.

    Required:

    * ``state_names`` (its state size :math:`n` is their number) and ``input_names`` (:math:`m`);
    * :meth:`rhs`, :meth:`observe` and ``tracked``, the six rows of :meth:`observe`'s output whose
      errors the controllers report, in channel order :math:`(x, y, z, \phi, \theta, \psi)`.

    Optional, with these defaults: ``x0_names`` (the layout of ``sim.x0``, of the scenario families'
    starts and of logged trajectories; default ``state_names``) with :meth:`initial_state` and
    :meth:`describe` between that layout and the state (default the identity); :meth:`project`
    after every integration step (identity); :meth:`vjp_rhs` (:meth:`rhs` itself); the
    ``[plant]`` section's schema ``fields`` / ``field_defaults`` and :meth:`build_params`; what the
    scenario families change: :meth:`scaled` (mass, inertia, drag; no default: it raises),
    :meth:`offset_start` and :meth:`rest_state`.
    """

    REQUIRED = ("name", "state_names", "input_names", "tracked", "rhs", "observe")

    state_names: ClassVar[tuple[str, ...]]
    input_names: ClassVar[tuple[str, ...]]
    tracked: ClassVar[tuple[int, ...]]
    fields: ClassVar[dict[str, Field]] = {}
    field_defaults: ClassVar[dict[str, Any]] = {}

    @required
    def rhs(self, x: jax.Array, u: jax.Array, d: jax.Array, params: Any) -> jax.Array:
        """The state derivative ``(n, *batch)`` of the state ``x (n, *batch)`` under the input
        ``u (m, *batch)`` and the disturbance ``d (6, *batch)`` (accelerations of the six
        channels), ``params`` the plant's parameter pytree."""
        raise NotImplementedError

    @required
    def observe(self, x: jax.Array) -> jax.Array:
        """What sensing sees of ``x``, ``(n_y, *batch)`` (measurement noise is added to it)."""
        raise NotImplementedError

    def vjp_rhs(self, x: jax.Array, u: jax.Array, d: jax.Array, params: Any) -> jax.Array:
        """:meth:`rhs` with a hand-written backward pass, where the plant has one (the adjoint
        chooses, :mod:`jaxsmc.sim.adjoint`); by default :meth:`rhs` itself."""
        return self.rhs(x, u, d, params)

    @property
    def x0_names(self) -> tuple[str, ...]:
        return self.state_names

    def initial_state(self, x0: jax.Array) -> jax.Array:
        """The state of a start ``x0`` given in the ``x0_names`` layout."""
        return x0

    def describe(self, x: jax.Array) -> jax.Array:
        """The state in the ``x0_names`` layout (logged trajectories, tilt checks)."""
        return x

    def project(self, x: jax.Array) -> jax.Array:
        """The state after an integration step, put back on its manifold (a unit quaternion)."""
        return x

    def build_params(self, section: dict, dtype) -> Any:
        """The parameter pytree of a validated ``[plant]`` section (default: none, ``()``)."""
        return ()

    def scaled(self, params: Any, mass: jax.Array, inertia: jax.Array, drag: jax.Array) -> Any:
        r"""The parameters of a scenario whose airframe differs from ``params``: the mass times
        :math:`1 + \delta_m` ``mass (*batch)``, the principal inertias times
        :math:`1 + \delta_J` ``inertia (3, *batch)``, the drag coefficients times
        :math:`1 + \delta_K` ``drag (6 or 1, *batch)`` (the ``model`` and ``airframe`` scenario
        families and the attacks' model mismatch). No default: a plant those families perturb
        defines it (the quadrotor's is :func:`jaxsmc.dynamics.quadrotor.scaled`)."""
        raise TypeError(
            f"plant {self.name!r} does not define scaled(params, mass, inertia, drag), which the "
            "model and airframe scenario families need"
        )

    def offset_start(self, x0: jax.Array, offset: jax.Array) -> jax.Array:
        """The start ``x0`` (``x0_names`` layout, ``(n0, *batch)``) moved by ``offset``
        ``(12, *batch)``, given in eq. (1)'s layout :data:`EQ1_LAYOUT` (the ``initial`` scenario
        family and the attacks' start offsets). The default adds each offset to the ``x0`` row of
        its name and needs all twelve names among ``x0_names``."""
        names = tuple(self.x0_names)
        missing = [n for n in EQ1_LAYOUT if n not in names]
        if missing:
            raise TypeError(f"plant {self.name!r}: offset_start needs x0_names rows {missing}; define it")
        if names == EQ1_LAYOUT:
            return x0 + offset
        rows = dict(zip(EQ1_LAYOUT, jnp.unstack(offset)))
        zero = jnp.zeros_like(offset[0])
        return x0 + jnp.stack([rows.get(n, zero) for n in names])

    def rest_state(self, position: jax.Array, yaw: jax.Array) -> jax.Array:
        """A start at rest and level at ``position (3, *batch)`` (m) with ``yaw (*batch)`` (rad),
        in the ``x0_names`` layout (the ``rest`` scenario family). The default sets the rows named
        ``x``, ``y``, ``z`` and ``psi`` and zeroes the others."""
        names = self.x0_names
        missing = [n for n in ("x", "y", "z", "psi") if n not in names]
        if missing:
            raise TypeError(f"plant {self.name!r}: rest_state needs x0_names rows {missing}; define it")
        rows = dict(zip(("x", "y", "z"), jnp.unstack(position)), psi=yaw)
        zero = jnp.zeros_like(yaw)
        return jnp.stack([rows.get(n, zero) for n in names])
