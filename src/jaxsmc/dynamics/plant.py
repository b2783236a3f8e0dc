r"""The plants the package ships, each a :class:`~jaxsmc.contracts.Plant` (the contract, with the
optional behaviour as its defaults): the quadrotor of eq. (1) and the rigid body
(:mod:`jaxsmc.dynamics.rigid`).

Register a new plant with :func:`jaxsmc.registry.register_plant`.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from .. import registry
from .._schema import any_real, nonneg, pos
from .._xla import quadrotor_vjp
from ..contracts import EQ1_LAYOUT, Plant
from . import quadrotor, rigid

EULER_NAMES = EQ1_LAYOUT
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


@dataclasses.dataclass(frozen=True)
class Quadrotor(Plant):
    """The paper's plant, eq. (1) (:mod:`jaxsmc.dynamics.quadrotor`): twelve states, four inputs
    :math:`U = (U_1, U_2, U_3, U_4)`, parameters :class:`~jaxsmc.dynamics.quadrotor.PlantParams`."""

    name = "quadrotor"
    state_names = EULER_NAMES
    input_names = ("U1", "U2", "U3", "U4")
    tracked = (0, 2, 4, 6, 8, 10)
    fields = QUADROTOR_FIELDS
    field_defaults = {"Omega_r": 0.0}

    def build_params(self, section: dict, dtype) -> quadrotor.PlantParams:
        return quadrotor.PlantParams(**{k: np.asarray(v, dtype) for k, v in section.items() if k != "kind"})

    @staticmethod
    def rhs(x, u, d, params) -> jax.Array:
        return quadrotor.dynamics(x, u, d, params)

    @staticmethod
    def vjp_rhs(x, u, d, params) -> jax.Array:
        return quadrotor_vjp.dynamics(x, u, d, params)

    @staticmethod
    def observe(x) -> jax.Array:
        return x

    @staticmethod
    def scaled(params, mass, inertia, drag):
        return quadrotor.scaled(params, mass, inertia, drag)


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

    @staticmethod
    def scaled(params, mass, inertia, drag):
        return quadrotor.scaled(params, mass, inertia, drag)  # the principal inertias; Jxy.. kept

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
