"""A plug-in controller with gains of its own: a cascaded PD. The position loop asks for the
acceleration :math:`\\ddot r - k_p e - k_d \\dot e` (plus gravity), eq. (3) turns it into thrust and
tilt, and the attitude loop asks for the angular acceleration :math:`-k_p e - k_d \\dot e` towards
that tilt and the reference yaw. It has no memory and no adaptive gains."""

import dataclasses

import jax.numpy as jnp

from jaxsmc import registry
from jaxsmc._pytree import pytree_dataclass
from jaxsmc._schema import pos
from jaxsmc.contracts import Controller, ControlOutput
from jaxsmc.control.base import attitude_command, cat, groups, nominal_plant, position_feedforward, reference
from jaxsmc.control.gains import Gains, GainSpec
from jaxsmc.dynamics.quadrotor import coupling

GAINS = {
    "kp_pd": GainSpec(pos(6), (0.1, 500.0), [4.0, 4.0, 4.0, 100.0, 100.0, 100.0], doc="k_p per channel"),
    "kd_pd": GainSpec(pos(6), (0.1, 100.0), [3.0, 3.0, 3.0, 20.0, 20.0, 20.0], doc="k_d per channel"),
}


@pytree_dataclass
class PDParams:
    gains: Gains
    plant: object


@dataclasses.dataclass(frozen=True)
class CascadedPD(Controller):
    name = "pd"

    @staticmethod
    def gain_specs(section):
        return dict(GAINS)

    @staticmethod
    def from_config(section):
        return CascadedPD()

    def params(self, cfg):
        return PDParams(cfg.gains, nominal_plant(cfg))

    def init(self, y, t, ref, params, ops=None):
        return ()

    def step(self, cs, y, t, ref, params, dt, ops=None):
        p = params.plant
        g_p, g_a = params.gains.split()
        r, dr, ddr = reference(ref, t, y)
        pos_, vel, ang, rate = groups(y)
        e_p, de_p = pos_ - r[0], vel - dr[0]
        acc = position_feedforward(ddr[0], vel, p) - g_p.kp_pd * e_p - g_p.kd_pd * de_p
        U1, tilt = attitude_command(p.m * acc, r[1][0])
        e_a, de_a = ang - cat(tilt, r[1]), rate - cat(jnp.zeros_like(tilt), dr[1])
        alpha = -g_a.kp_pd * e_a - g_a.kd_pd * de_a + jnp.split(p.c, [3])[1] * rate - coupling(rate, p)
        U = cat(U1[None], alpha / p.f)
        return ControlOutput(U, cs, {"e": cat(e_p, e_a)})


registry.register_controller(CascadedPD(), replace=True)
