r"""A cascaded PID controller, as in the PX4 and Crazyflie flight stacks: controller kind ``pid``.

Two cascades of a proportional outer loop around a PID inner loop, one on the translation and one
on the rotation; eq. (3) (:func:`jaxsmc.control.base.attitude_command`) joins them. Interface:
:class:`jaxsmc.contracts.Controller`; configured by ``[controller] kind = "pid"`` and the ``[gains]`` table
:data:`GAINS` (the preset ``pid`` holds the defaults).

Shapes: every per-channel array is ``(n, *batch)`` with the batch axes trailing, as in
:mod:`jaxsmc.control.smc`. Errors are measured minus reference, :math:`e = q - q_d`.

**Position loop**, channel :math:`i \in \{x, y, z\}` (position :math:`p_i`, velocity :math:`v_i`,
reference :math:`r_i, \dot r_i, \ddot r_i`):

.. math::
    e_i = p_i - r_i, \qquad v^{sp}_i = \dot r_i - k_{p,i}\, e_i, \qquad
    \epsilon_i = v^{sp}_i - v_i \;\;(\mathrm{m/s}),

    a_i = \ddot r_i + g\,[i = z] + c_i v_i + \mathrm{PID}_i(\epsilon_i) \;\;(\mathrm{m/s^2}),
    \qquad u = m\,a \;\;(\mathrm{N}),

with the drag compensation :math:`c_i v_i` of the nominal model (:math:`c_{1..3} = K/m`). Eq. (3)
turns :math:`u` into :math:`U_1, \phi_d, \theta_d`; :math:`\psi_d` is the reference's yaw.

**Attitude loop**, channel :math:`j \in \{\phi, \theta, \psi\}` (angle :math:`\eta_j`, rate
:math:`\omega_j`, command :math:`\eta^{c} = (\phi_d, \theta_d, \psi_d)`):

.. math::
    e_j = \eta_j - \eta^c_j, \qquad \omega^{sp}_j = \dot\eta^{ff}_j - k_{p,j}\, e_j, \qquad
    \epsilon_j = \omega^{sp}_j - \omega_j \;\;(\mathrm{rad/s}),

    \alpha_j = \ddot\eta^{ff}_j + \mathrm{PID}_j(\epsilon_j) \;\;(\mathrm{rad/s^2}), \qquad
    U_{2,3,4} = \big(\alpha + c_{4..6}\,\omega - \mathrm{coupling}(\omega)\big) / f_{1,2,3}
    \;\;(\mathrm{N\,m}),

where the feed-forward :math:`(\dot\eta^{ff}, \ddot\eta^{ff})` is the reference's yaw rate and
acceleration on :math:`\psi` and zero on :math:`\phi, \theta` (the commanded roll and pitch are
not differentiated, as in PX4's attitude loop; the PID has no command filter). The yaw error is
not wrapped to :math:`(-\pi, \pi]`.

**The inner PID** (the same law in each of the six channels, gains per channel):

.. math::
    \mathrm{PID}(\epsilon) = k_v\,\epsilon + I + k_d\,D, \qquad
    D = \omega_d\,(\epsilon - w), \qquad \dot w = D,

    \dot I = k_i\,\epsilon, \qquad |I| \le i_{max}.

:math:`D` is the derivative of the error through a first-order low-pass filter
:math:`\omega_d s / (s + \omega_d)`: :math:`w` is the low-passed error, started at
:math:`\epsilon(0)` so that :math:`D(0) = 0` (no derivative kick at start-up). The integral
:math:`I` is kept in the units of the output (m/s², rad/s²) and clamped to
:math:`[-i_{max}, i_{max}]` after every update (anti-windup by clamping, as PX4's velocity
integrator): it can cancel a constant disturbance of at most :math:`i_{max}`, and saturated it
stops growing at once, so it unwinds as soon as the error changes sign.

Discrete time (SPEC): at sample :math:`k` the command is computed from :math:`I_k, w_k` and the
state; the memory advances by forward Euler, :math:`I_{k+1} = \mathrm{clip}(I_k + \Delta t\,k_i
\epsilon_k, \pm i_{max})`, :math:`w_{k+1} = w_k + \Delta t\,D_k` (stable for
:math:`\omega_d \Delta t < 2`). Starting memory: :math:`I_0 = 0`, :math:`w_0 = \epsilon_0`.

The law is smooth in the gains and the state except at the clamp (and eq. (3)'s arcsin clip), so
its gradients are those of an ordinary smooth loop; of ``ops`` (the surrogates) it uses only the
clips of the limits.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp

from .. import registry
from .._pytree import pytree_dataclass
from .._schema import nonneg, pos
from ..contracts import Controller, ControlOutput
from ..dynamics.quadrotor import PlantParams, coupling
from .base import (
    LIMIT_DEFAULTS,
    LIMIT_FIELDS,
    Limits,
    attitude_command,
    cat,
    eq3_yaw,
    groups,
    limit_force,
    limits_of,
    nominal_plant,
    position_feedforward,
    reference,
)
from .gains import Gains, GainSpec
from .surrogates import EXACT

GAINS: dict[str, GainSpec] = {
    "kp": GainSpec(
        pos(6),
        (0.1, 100.0),
        [3.0, 3.0, 4.0, 25.0, 25.0, 25.0],
        doc=r"k_p, outer P: velocity (rate) setpoint per unit of position (angle) "
        r"error, 1/s; the outer loop's bandwidth, rad/s",
    ),
    "kv": GainSpec(
        pos(6),
        (0.5, 1000.0),
        [15.0, 15.0, 20.0, 150.0, 150.0, 150.0],
        doc=r"k_v, inner P: m/s² per m/s of velocity error (rad/s² per rad/s of rate "
        r"error), 1/s; the inner loop's bandwidth, rad/s",
    ),
    "ki": GainSpec(
        nonneg(6),
        (0.01, 20000.0),
        [40.0, 40.0, 80.0, 500.0, 500.0, 500.0],
        doc=r"k_i, inner I: \dot I = k_i \epsilon, 1/s² (I in m/s², rad/s²)",
    ),
    "kd": GainSpec(
        nonneg(6),
        (1e-4, 1.0),
        [0.02, 0.02, 0.02, 0.02, 0.02, 0.02],
        doc=r"k_d, inner D: output per unit of the filtered error derivative D, "
        r"dimensionless (s times 1/s)",
    ),
    "wd": GainSpec(
        pos(6),
        (1.0, 1000.0),
        [50.0, 50.0, 50.0, 200.0, 200.0, 200.0],
        doc=r"\omega_d, cut-off of the derivative's first-order filter, rad/s "
        r"(keep \omega_d \Delta t < 2)",
    ),
    "i_max": GainSpec(
        pos(6),
        (0.1, 100.0),
        [5.0, 5.0, 5.0, 10.0, 10.0, 10.0],
        doc=r"i_{max}, anti-windup clamp |I| \le i_{max} of the integral, "
        r"m/s² (x, y, z), rad/s² (\phi, \theta, \psi)",
    ),
}
r"""The PID gains, 6-vectors in channel order :math:`(x, y, z \mid \phi, \theta, \psi)`; defaults:
presets/pid.toml says where they come from."""


@pytree_dataclass
class PIDParams:
    """What the PID knows: its gains, the nominal plant model (drag, inertias, coupling) and its
    limits (None without ``limits``)."""

    gains: Gains
    plant: PlantParams
    limits: Limits | None = None


class PIDState(NamedTuple):
    """PID memory, each ``(3, *batch)``: the integrals :math:`I` of the velocity loop (m/s²) and
    of the rate loop (rad/s²), and the low-passed errors :math:`w` of the derivative filters of
    the two loops (m/s, rad/s). Kept as two groups, like the sliding-mode memory."""

    i_p: jax.Array
    i_a: jax.Array
    w_p: jax.Array
    w_a: jax.Array


def _inner(err, integ, w, g: Gains, dt):
    r"""The inner PID of one group: output :math:`k_v\epsilon + I + k_d D`, :math:`I_{k+1}`,
    :math:`w_{k+1}`."""
    D = g.wd * (err - w)
    out = g.kv * err + integ + g.kd * D
    return out, jnp.clip(integ + dt * g.ki * err, -g.i_max, g.i_max), w + dt * D


@dataclasses.dataclass(frozen=True)
class CascadedPID(Controller):
    """Cascaded PID: P on position → velocity PID → eq. (3) → P on attitude → rate PID. With
    ``limits``, the force command passes :func:`jaxsmc.control.base.limit_force` (tilt limit,
    thrust range, vertical first) before eq. (3), as in PX4."""

    limits: bool = False
    tilt_max: float = 35.0
    tilt_yaw: str = "reference"

    name = "pid"
    logged = ("e",)
    fields = dict(LIMIT_FIELDS)
    field_defaults = dict(LIMIT_DEFAULTS)

    # --- configuration -------------------------------------------------------------------------
    @staticmethod
    def gain_specs(section: dict) -> dict:
        """``[gains]`` of a PID config: :data:`GAINS` (the PID has no other fields)."""
        return dict(GAINS)

    @staticmethod
    def from_config(section: dict) -> CascadedPID:
        return CascadedPID(
            limits=section["limits"], tilt_max=section["tilt_max"], tilt_yaw=section["tilt_yaw"]
        )

    def params(self, cfg) -> PIDParams:
        return PIDParams(cfg.gains, nominal_plant(cfg), limits_of(cfg, self.tilt_max, self.limits))

    # --- the law -------------------------------------------------------------------------------
    @staticmethod
    def _position(x, t, ref, p: PlantParams, g_p: Gains):
        """The position loop up to the inner PID: ``(e_p, eps_p, a_ff, ang, rate, (r, dr, ddr))``
        with the feed-forward :math:`a_{ff} = \\ddot r + g\\,[i = z] + c\\,v` (m/s²)."""
        r, dr, ddr = reference(ref, t, x)
        pos_, vel, ang, rate = groups(x)
        e_p = pos_ - r[0]
        eps_p = dr[0] - g_p.kp * e_p - vel
        a_ff = position_feedforward(ddr[0], vel, p)
        return e_p, eps_p, a_ff, ang, rate, (r, dr, ddr)

    def _attitude(self, u, ang, rate, ref_t, g_a: Gains, params: PIDParams, ops=None):
        """The limits (if any), eq. (3), then the attitude loop up to the inner PID:
        ``(U1, cmd, e_a, eps_a, alpha_ff)``."""
        r, dr, ddr = ref_t
        if params.limits is not None:
            p = params.plant
            u = limit_force(u, params.limits, p.m, p.g, ops or EXACT)
        U1, cmd = attitude_command(u, eq3_yaw(self.tilt_yaw, r, ang))
        zero = jnp.zeros_like(cmd)
        e_a = ang - cat(cmd, r[1])
        eps_a = cat(zero, dr[1]) - g_a.kp * e_a - rate
        return U1, cmd, e_a, eps_a, cat(zero, ddr[1])

    def init(self, x, t, ref, params: PIDParams, ops=None) -> PIDState:
        """Memory at time ``t`` for state ``x``: integrals zero, derivative filters at the
        initial errors (so :math:`D(0) = 0`)."""
        p = params.plant
        g_p, g_a = params.gains.split()
        _, eps_p, a_ff, ang, rate, ref_t = self._position(x, t, ref, p, g_p)
        u = p.m * (a_ff + g_p.kv * eps_p)  # the step-0 force: I = 0, D = 0
        eps_a = self._attitude(u, ang, rate, ref_t, g_a, params, ops)[3]
        return PIDState(i_p=jnp.zeros_like(eps_p), i_a=jnp.zeros_like(eps_a), w_p=eps_p, w_a=eps_a)

    def step(self, cs: PIDState, x, t, ref, params: PIDParams, dt, ops=None):
        """One sample: a :class:`~jaxsmc.contracts.ControlOutput` of ``U_k (4,)``, the next memory
        and the signals; the signals are ``e`` (position
        errors, and attitude errors against the commanded attitude) and ``eps`` (the six
        inner-loop errors :math:`\\epsilon`, m/s and rad/s) ``(6,)``, ``att_cmd``
        :math:`(\\phi_d, \\theta_d)` ``(2,)`` and ``integral`` :math:`I` ``(6,)``."""
        p = params.plant
        g_p, g_a = params.gains.split()
        e_p, eps_p, a_ff, ang, rate, ref_t = self._position(x, t, ref, p, g_p)
        fb_p, i_p, w_p = _inner(eps_p, cs.i_p, cs.w_p, g_p, dt)
        U1, cmd, e_a, eps_a, alpha_ff = self._attitude(
            p.m * (a_ff + fb_p), ang, rate, ref_t, g_a, params, ops
        )
        fb_a, i_a, w_a = _inner(eps_a, cs.i_a, cs.w_a, g_a, dt)
        alpha = alpha_ff + fb_a + jnp.split(p.c, [3])[1] * rate - coupling(rate, p)
        U = cat(U1[None], alpha / p.f)
        signals = {
            "e": cat(e_p, e_a),
            "eps": cat(eps_p, eps_a),
            "att_cmd": cmd,
            "integral": cat(cs.i_p, cs.i_a),
        }
        return ControlOutput(U, PIDState(i_p=i_p, i_a=i_a, w_p=w_p, w_a=w_a), signals)


registry.register_controller(CascadedPID())
