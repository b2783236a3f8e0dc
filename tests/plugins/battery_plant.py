"""A plug-in plant with a state and parameters of its own: the quadrotor of eq. (1) on a battery
whose voltage sags as it drains, so the thrust and torques it delivers fall over the flight.

A thirteenth state, the drained fraction :math:`q` of the battery's charge, grows with the
collective thrust, :math:`\\dot q = U_1 / (m g\\,T_{cap})` (``capacity`` :math:`T_{cap}`: the
seconds of hover one charge gives); the airframe receives :math:`(1 - \\sigma q)\\,U` (``sag``
:math:`\\sigma`). The controller sees the twelve states of eq. (1) and keeps its nominal model
(the sag is an unmodelled loss of control authority).
"""

import dataclasses

import jax.numpy as jnp
import numpy as np

from jaxsmc import registry
from jaxsmc._pytree import Array, pytree_dataclass
from jaxsmc._schema import pos
from jaxsmc.contracts import Plant
from jaxsmc.dynamics import quadrotor
from jaxsmc.dynamics.plant import EULER_NAMES, QUADROTOR_FIELDS


@pytree_dataclass
class BatteryParams(quadrotor.PlantParams):
    """Eq. (1)'s parameters (the controller's nominal model reads them) and the battery's."""

    sag: Array  # fraction of the command lost on an empty battery
    capacity: Array  # s of hover on one charge


@dataclasses.dataclass(frozen=True)
class BatteryQuadrotor(Plant):
    name = "battery_quad"
    state_names = (*EULER_NAMES, "drained")
    input_names = ("U1", "U2", "U3", "U4")
    tracked = (0, 2, 4, 6, 8, 10)
    fields = {**QUADROTOR_FIELDS, "sag": pos(), "capacity": pos()}
    field_defaults = {"Omega_r": 0.0, "sag": 0.3, "capacity": 2.0}

    @property
    def x0_names(self):
        return EULER_NAMES  # sim.x0 and the scenario families' starts: eq. (1)'s layout

    def initial_state(self, x0):
        return jnp.concatenate([x0, jnp.zeros_like(x0[:1])])  # a full battery

    def describe(self, x):
        return x[:12]

    def observe(self, x):
        return x[:12]

    def rhs(self, x, u, d, p):
        drained = x[12]
        delivered = u * (1.0 - p.sag * jnp.clip(drained, 0.0, 1.0))
        dx = quadrotor.dynamics(x[:12], delivered, d, p)
        ddrained = u[0] / (p.m * p.g * p.capacity)
        return jnp.concatenate([dx, ddrained[None]])

    def scaled(self, params, mass, inertia, drag):
        return quadrotor.scaled(params, mass, inertia, drag)  # the battery's own fields kept

    def build_params(self, section, dtype):
        return BatteryParams(**{k: np.asarray(v, dtype) for k, v in section.items() if k != "kind"})


registry.register_plant(BatteryQuadrotor(), replace=True)
