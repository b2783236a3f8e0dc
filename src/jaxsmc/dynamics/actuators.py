r"""The actuators the package ships, each a :class:`~jaxsmc.contracts.Actuator` (the contract:
``init`` and ``step``, and optional behaviour with identity defaults): the paper's ideal actuator
and four rotors behind a mixer (:mod:`jaxsmc.dynamics.rotors`).

Register a new actuator with :func:`jaxsmc.registry.register_actuator`.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .. import registry
from .._schema import ConfigError, Field, nonneg, pos
from .._xla import desaturation_vjp
from ..contracts import Actuator
from . import rotors as R


@dataclasses.dataclass(frozen=True)
class Ideal(Actuator):
    """The paper's actuator: the plant receives the command itself, at once (the identity)."""

    name = "ideal"

    @staticmethod
    def init(u, params):
        return ()

    @staticmethod
    def step(state, u, params, h, ops=None):
        return u, state, {}


@dataclasses.dataclass(frozen=True)
class Rotors(Actuator):
    r"""Four rotors behind a mixer (:mod:`jaxsmc.dynamics.rotors`).

    Per controller sample: the command :math:`(U_1, U_2, U_3, U_4)` is allocated to rotor thrusts and
    desaturated (``desaturation``), giving speed commands :math:`\omega_{cmd} = \sqrt{T/k_f}`
    within :math:`[\omega_{min}, \omega_{max}]`; the plant receives the wrench of the current
    rotor speeds :math:`\omega_k` (held over the step) and :math:`\Omega_r(\omega_k)`; the speeds
    then follow :math:`\omega_{cmd}` through the motor lag (``lag``, exact discretisation), or
    equal it at once without one. Memory: :math:`\omega` ``(4, *batch)``, started at the speeds
    of the first command (so a hover command starts in equilibrium).

    Logged: ``omega_cmd``, ``omega`` (rad/s), ``thrust`` (N) and ``domega`` (the speeds' mean
    rate over the step, rad/s²) ``(4,)`` per step, and ``saturated`` (the allocation had to change
    the command).
    """

    layout: str = "x"
    desaturation: str = "sequential"
    lag: bool = True
    hand_vjp: bool = False  # set by the adjoint (jaxsmc.sim.adjoint), not by a config

    def with_hand_vjp(self, on: bool = True) -> Rotors:
        """The same actuator, differentiated through the hand-written backward pass of the
        sequential desaturation (:mod:`jaxsmc._xla.desaturation_vjp`), or (``on=False``) through
        JAX's own derivative, which forward mode needs."""
        return dataclasses.replace(self, hand_vjp=on)

    @property
    def _core(self):
        """The sequential scheme's core with its hand-written backward pass, or None (plain)."""
        return desaturation_vjp.sequential if self.hand_vjp and self.desaturation == "sequential" else None

    name = "rotors"
    fields = {
        "layout": Field("str", choices=tuple(R.LAYOUTS)),
        "desaturation": Field("str", choices=R.DESATURATIONS),
        "lag": Field("bool"),
        "kf": pos(),
        "km": pos(),
        "arm": pos(),
        "w_min": nonneg(),
        "w_max": pos(),
        "tau_up": nonneg(),
        "tau_down": nonneg(),
    }
    field_defaults = {"layout": "x", "desaturation": "sequential", "lag": True}

    @staticmethod
    def validate(section: dict, raw: dict) -> None:
        """Cross-field checks: speed limits ordered, time constants positive where a lag is
        asked for, thrust-to-weight above 1."""
        if section["w_max"] <= section["w_min"]:
            raise ConfigError(
                f"actuator.w_max: {section['w_max']:g} rad/s must exceed "
                f"actuator.w_min = {section['w_min']:g}"
            )
        if section["lag"]:
            for key in ("tau_up", "tau_down"):
                if section[key] <= 0:
                    raise ConfigError(
                        f"actuator.{key}: must be > 0 s with actuator.lag = true, got {section[key]:g}"
                    )
        weight = raw["plant"]["m"] * raw["plant"]["g"]
        ratio = 4.0 * section["kf"] * section["w_max"] ** 2 / weight
        if ratio <= 1.0:
            raise ConfigError(
                f"actuator.w_max: thrust-to-weight 4 kf w_max^2 / (m g) = {ratio:.3g} must exceed 1 "
                "(the airframe cannot hover)"
            )

    @staticmethod
    def from_config(section: dict) -> Rotors:
        return Rotors(layout=section["layout"], desaturation=section["desaturation"], lag=section["lag"])

    @staticmethod
    def build_params(section: dict, dtype) -> R.RotorParams:
        names = [f.name for f in dataclasses.fields(R.RotorParams)]
        return R.RotorParams(**{k: np.asarray(section[k], dtype) for k in names})

    def realize(self, u, p, ops=None):
        return self.prepare_realized(u, p, ops)[1]

    def prepare(self, u, p, ops=None):
        """Speed commands ``omega_cmd (4, *batch)`` and the ``saturated`` flag of a command."""
        return self.prepare_realized(u, p, ops)[0]

    def prepare_realized(self, u, p, ops=None):
        """:meth:`prepare` and :meth:`realize` of one command, from one desaturation."""
        T, saturated, wrench = R.desaturate_all(
            u, self.desaturation, self.layout, p, ops=ops or R.EXACT, core=self._core
        )
        return {"omega_cmd": R.speeds(T, p), "saturated": saturated}, wrench

    def init(self, u, p):
        return self.prepare(u, p)["omega_cmd"]

    def step(self, w, cmd, p, h, ops=None):
        w_cmd = cmd["omega_cmd"]
        if not self.lag:
            w = w_cmd
        thrust = p.kf * w * w
        U = R.mix(thrust, self.layout, p)
        w_next = R.lag(w, w_cmd, p, h) if self.lag else w_cmd
        info = {
            "omega_cmd": w_cmd,
            "omega": w,
            "thrust": thrust,
            "saturated": cmd["saturated"],
            "domega": (w_next - w) / h,
        }
        return U, w_next, info

    @staticmethod
    def thrust_range(p):
        """The collective thrust the rotors can give, :math:`[4T_{min}, 4T_{max}]` (N)."""
        return 4.0 * p.T_min, 4.0 * p.T_max

    @staticmethod
    def feed(plant_params, info):
        r"""The plant parameters with the rotors' :math:`\Omega_r` over the step, and its rate
        :math:`\dot\Omega_r` where the plant has one (the rigid body's spin-up reaction torque)."""
        fed = {"Omega_r": R.Omega_r(info["omega"])}
        if "dOmega_r" in {f.name for f in dataclasses.fields(plant_params)}:
            fed["dOmega_r"] = R.Omega_r(info["domega"])
        return dataclasses.replace(plant_params, **fed)


registry.register_actuator(Ideal())
registry.register_actuator(Rotors())
