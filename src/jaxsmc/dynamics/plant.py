r"""The plant stage: its interface (:class:`Plant`, with the optional behaviour as defaults), the
quadrotor of eq. (1) and the rigid body (:mod:`jaxsmc.dynamics.rigid`) as two of them.

A plant is a static object (a frozen dataclass) with

* ``name``; ``state_names`` (its state size is their number) and ``input_names``;
* ``rhs(x, u, d, params) -> dx``: the state derivative, ``x (n, *batch)``, ``u (m, *batch)``,
  ``d`` the disturbance ``(6, *batch)`` (accelerations of the six channels), ``params`` a pytree;
  optionally ``vjp_rhs``, the same function with a hand-written backward pass (the adjoint
  chooses, :mod:`jaxsmc.sim.adjoint`);
* ``observe(x) -> y``: what sensing sees (measurement noise is added to it);
* ``tracked``: the six rows of ``y`` whose errors the controllers report, in channel order
  :math:`(x, y, z, \phi, \theta, \psi)` (so that the true errors can be recovered from noisy ones).

and, with the defaults of :class:`Plant`: ``x0_names`` (the layout of ``sim.x0``, of the scenario
families' starts and of logged trajectories; default ``state_names``), ``initial_state(x0)`` and
``describe(x)`` (from that layout to the state and back; default the identity), ``project(x)``
(applied after every integration step: the rigid body's unit quaternion; default the identity),
``fields`` and ``field_defaults`` (the schema of its ``[plant]`` section) and
``build_params(section, dtype)`` (the parameter pytree).

Register a new plant with :func:`jaxsmc.registry.register_plant`.
"""

from __future__ import annotations

import dataclasses
import inspect
import types
from typing import Any, ClassVar

import jax
import jax.numpy as jnp
import numpy as np

from .. import registry
from .._schema import Field, any_real, nonneg, pos
from .._xla import quadrotor_vjp
from . import quadrotor, rigid

EULER_NAMES = ("x", "vx", "y", "vy", "z", "vz", "phi", "dphi", "theta", "dtheta", "psi", "dpsi")
"""Eq. (1)'s state layout: positions and Euler angles, each followed by its rate."""


QUADROTOR_FIELDS = {
    "g": pos(),
    "m": pos(),
    "Jx": pos(),
    "Jy": pos(),
    "Jz": pos(),
    "Jr": nonneg(),
    "K": nonneg(6),
    "Omega_r": any_real(),
}
"""The ``[plant]`` keys of eq. (1) (:class:`~jaxsmc.dynamics.quadrotor.PlantParams`)."""


class Plant:
    """Defaults of a plant's optional behaviour (see the module docstring): a plant with eq. (1)'s
    parameters and layout unless it says otherwise."""

    name: ClassVar[str]
    state_names: ClassVar[tuple[str, ...]]
    fields: ClassVar[dict[str, Field]] = QUADROTOR_FIELDS
    field_defaults: ClassVar[dict[str, Any]] = {"Omega_r": 0.0}
    params_class: ClassVar[Any] = quadrotor.PlantParams

    @property
    def x0_names(self) -> tuple[str, ...]:
        return self.state_names

    @staticmethod
    def initial_state(x0):
        return x0

    @staticmethod
    def describe(x):
        return x

    @staticmethod
    def project(x):
        return x

    def build_params(self, section: dict, dtype):
        """The parameter pytree of a validated ``[plant]`` section (``params_class`` of its keys)."""
        return self.params_class(**{k: np.asarray(v, dtype) for k, v in section.items() if k != "kind"})


def hook(plant, name: str):
    """``plant``'s optional attribute or method ``name``, or :class:`Plant`'s default (bound to
    ``plant``) for a plug-in that does not derive from :class:`Plant`."""
    if isinstance(plant, Plant) or hasattr(plant, name):
        return getattr(plant, name)
    default = inspect.getattr_static(Plant, name)
    if isinstance(default, property):
        return default.fget(plant)
    if isinstance(default, staticmethod):
        return default.__func__
    if inspect.isfunction(default):
        return types.MethodType(default, plant)
    return default


@dataclasses.dataclass(frozen=True)
class Quadrotor(Plant):
    """The paper's plant, eq. (1) (:mod:`jaxsmc.dynamics.quadrotor`): twelve states, four inputs
    :math:`U = (U_1, U_2, U_3, U_4)`, parameters :class:`~jaxsmc.dynamics.quadrotor.PlantParams`."""

    name = "quadrotor"
    state_names = EULER_NAMES
    input_names = ("U1", "U2", "U3", "U4")
    tracked = (0, 2, 4, 6, 8, 10)

    @staticmethod
    def rhs(x, u, d, params) -> jax.Array:
        return quadrotor.dynamics(x, u, d, params)

    @staticmethod
    def vjp_rhs(x, u, d, params) -> jax.Array:
        return quadrotor_vjp.dynamics(x, u, d, params)

    @staticmethod
    def observe(x) -> jax.Array:
        return x


@dataclasses.dataclass(frozen=True)
class RigidBody(Plant):
    r"""The quadrotor as a rigid body (:mod:`jaxsmc.dynamics.rigid`): fourteen states (quaternion
    attitude, body rates, unwrapped yaw), parameters :class:`~jaxsmc.dynamics.rigid.RigidParams`.
    Its ``sim.x0`` and logged trajectories are in eq. (1)'s layout (Euler angles and rates), and the
    controller sees that layout too (:func:`~jaxsmc.dynamics.rigid.observe`); the quaternion is
    renormalised after every integration step."""

    name = "rigid"
    state_names = rigid.STATE_NAMES
    input_names = ("U1", "U2", "U3", "U4")
    tracked = (0, 2, 4, 6, 8, 10)
    fields = {
        **QUADROTOR_FIELDS,
        "Jxy": any_real(),
        "Jxz": any_real(),
        "Jyz": any_real(),
    }
    field_defaults = {"Omega_r": 0.0, "Jxy": 0.0, "Jxz": 0.0, "Jyz": 0.0}

    @property
    def x0_names(self) -> tuple[str, ...]:
        return EULER_NAMES

    @staticmethod
    def rhs(x, u, d, params) -> jax.Array:
        return rigid.dynamics(x, u, d, params)

    @staticmethod
    def observe(x) -> jax.Array:
        return rigid.observe(x)

    @staticmethod
    def initial_state(x0):
        return rigid.from_euler(x0)

    @staticmethod
    def describe(x):
        return rigid.observe(x)

    @staticmethod
    def project(x):
        return rigid.normalize(x)

    def build_params(self, section: dict, dtype) -> rigid.RigidParams:
        arr = lambda v: np.asarray(v, dtype)  # noqa: E731
        kw = {k: arr(v) for k, v in section.items() if k != "kind"}
        return rigid.RigidParams(**kw, dOmega_r=arr(0.0))


def tracked_rows(plant, y) -> jax.Array:
    """The rows ``plant.tracked`` of ``y``, ``(6, *batch)`` (one unstack, one stack)."""
    r = jnp.unstack(y)
    return jnp.stack([r[i] for i in plant.tracked])


registry.register_plant(Quadrotor())
registry.register_plant(RigidBody())
