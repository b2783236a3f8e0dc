r"""The cascade of eq. (3): position loop → desired attitude → command filter → attitude loop.

Shapes: every per-channel array is ``(n, *batch)`` with the batch axes trailing (empty for one
scenario), so one code path serves a single rollout and a batch laid out with the batch as the
minor (contiguous) axis.

At every sample the controller reads the state :math:`x_k` and its own memory and returns
:math:`U_k` with the derivatives of its memory; memory advances by forward Euler (SPEC, discrete-time
semantics). It is the controller stage ``smc`` (interface: :mod:`jaxsmc.control.base`), configured by
``[controller] kind = "smc"``, ``surface`` and ``switching`` (registered names: surfaces in
:mod:`jaxsmc.control.surfaces`, switching laws in :mod:`jaxsmc.control.switching`, plug-ins too).

Position channel :math:`i \in \{x,y,z\}`: :math:`u_p = m\,(a_{eq} + u_{sw})` with
:math:`a_{eq} = \ddot r_{d,i} + g[i=z] + c_i v_i + \text{acc\_corr}_i` (eqs. 7, 11). Then eq. (3)
(:func:`jaxsmc.control.base.attitude_command`) gives :math:`U_1, \phi_d, \theta_d`.

Command filter (reading) for :math:`\phi_d, \theta_d`: :math:`\ddot\phi_f = \omega_n^2(\phi_d - \phi_f)
- 2\omega_n\dot\phi_f`, started at :math:`(\phi_d(0), 0)`; :math:`\omega_n` (rad/s) is the
controller's own parameter, ``[controller] wn`` (:class:`CommandFilter`, tuned like a gain). Attitude channel
:math:`i \in \{\phi,\theta,\psi\}` tracks :math:`(\phi_f, \theta_f, \psi_d)`:
:math:`U_{2,3,4} = (a_{eq} + u_{sw})/f_{1,2,3}` with :math:`a_{eq} = \ddot r_i + c_i\omega_i
- \text{coupling}_i + \text{acc\_corr}_i` (eqs. 10, 12).

Saturation-aware (``[controller] limits = true``; with ``false``, the default, the laws above
exactly): the force command passes :func:`jaxsmc.control.base.limit_force` (tilt limit, thrust
range, vertical first) before eq. (3), and the input the actuator will settle to,
:math:`\bar U` = ``realize``:math:`(U)` (the rotors' desaturation), is compared with the command.
The excess :math:`\Delta = \bar a - a` of the realised over the commanded acceleration of each
channel (m/s², rad/s²) enters :math:`\dot S = u_{sw} + \Delta` on the nominal model, and
``anti_windup`` chooses what the memory does with it:

* ``off``: nothing (the paper's laws, which wind up: :math:`v` and :math:`\zeta_1` grow against a
  :math:`\Delta` no input can remove);
* ``backcalc``: back-calculation (Åström and Hägglund, *PID Controllers*, 1995, §3.5) on the
  super-twisting integral, :math:`\dot v = -\zeta_2\,\mathrm{sign}(S) + \Delta/T_t` with
  :math:`T_t` = ``aw_time`` (s);
* ``conditioned``: conditioning of the surface's integral (Hanus, Kinnaert and Henrotte,
  Automatica 23, 1987): :math:`\dot I = \lambda_1\mathrm{sig}(e)^{\gamma_1} +
  \lambda_2\mathrm{sig}(\dot e)^{\gamma_2} - \Delta`, so that :math:`\dot S = u_{sw}`: the
  surface follows what the airframe can do and neither :math:`v` nor :math:`\zeta_1` sees the
  saturation (needs a surface with an integral, ``itsmc``).

Both schemes also stop the growth of :math:`\zeta_1` on a channel while it saturates,
:math:`|\Delta| > 10^{-3}` (conditional adaptation: :math:`\dot\zeta_1 \le 0` there).
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .. import registry
from .._pytree import Array, pytree_dataclass
from .._schema import ConfigError, Field, pos
from ..contracts import Controller, ControlOutput
from ..dynamics.quadrotor import PlantParams, coupling
from . import surfaces as _surfaces  # noqa: F401  (registers the built-in surfaces)
from . import switching as _switching  # noqa: F401  (registers the built-in switching laws)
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
from .surrogates import EXACT, Ops
from .switching import STState

WN_BOUNDS = (20.0, 2000.0)
"""The command filter's default tuning bounds, rad/s."""


@pytree_dataclass
class CommandFilter:
    """The cascade's own parameter (``[controller] wn``): the natural frequency ``wn`` (rad/s,
    a scalar, or ``(*batch)``) of the critically damped filter of the attitude command."""

    wn: Array


@pytree_dataclass
class ControllerParams:
    """What the controller knows: its gains, the nominal plant model, the command-filter ωn (rad/s)
    and its :class:`~jaxsmc.control.base.Limits` (None without ``limits``)."""

    gains: Gains
    plant: PlantParams
    wn: Array
    limits: Limits | None = None


ANTI_WINDUP = ("off", "backcalc", "conditioned")


class ControllerState(NamedTuple):
    """Controller memory.

    surf_p, surf_a: surface memory of the position and attitude groups (ITSMC: the integral I, ``(3,)``);
    st_p, st_a: switching-law memory of the two groups (``v``, ``zeta1``, each ``(3,)``; kept apart,
    not as one ``(6,)`` pair split every step, whose transpose XLA ran as a slow concatenation);
    filt_angle, filt_rate: command-filter state :math:`(\\phi_f, \\theta_f)` and rates, ``(2,)`` each.
    """

    surf_p: Any
    surf_a: Any
    st_p: STState
    st_a: STState
    filt_angle: jax.Array
    filt_rate: jax.Array


@dataclasses.dataclass(frozen=True)
class SlidingMode(Controller):
    """Sliding-mode cascade with a static choice of surface and switching law (registered names).

    ``ops`` is kept for callers of the flat layout (``Cascade("itsmc", ops=...)``); the rollout
    passes the config's ``ops`` to :meth:`init` and :meth:`step`."""

    surface: str = "itsmc"
    switching: str = "adaptive_st"
    ops: Ops = EXACT
    limits: bool = False
    tilt_max: float = 35.0
    anti_windup: str = "off"
    aw_time: float = 0.05
    tilt_yaw: str = "reference"

    name = "smc"
    PARAMS = {
        "wn": GainSpec(pos(), WN_BOUNDS, 200.0, doc=r"\omega_n, the command filter's frequency, rad/s"),
    }
    fields = {
        "surface": Field("str"),
        "switching": Field("str"),
        **LIMIT_FIELDS,
        "anti_windup": Field("str", choices=ANTI_WINDUP),
        "aw_time": pos(),
    }
    field_defaults = {
        "surface": "itsmc",
        "switching": "adaptive_st",
        **LIMIT_DEFAULTS,
        "anti_windup": "off",
        "aw_time": 0.05,
    }

    # --- configuration -------------------------------------------------------------------------
    @staticmethod
    def choices() -> dict[str, tuple[str, ...]]:
        """The registered names each ``[controller]`` field may take."""
        return {"surface": tuple(registry.SURFACES), "switching": tuple(registry.SWITCHING)}

    @staticmethod
    def gain_specs(section: dict) -> dict:
        """``[gains]`` of a sliding-mode config: the switching law's gains and those of every
        registered surface (one preset serves every surface), surfaces first."""
        specs = {}
        for surf in registry.SURFACES.values():
            specs.update(surf.GAINS)
        specs.update(registry.lookup("switching", section["switching"]).GAINS)
        return specs

    @staticmethod
    def validate(section: dict, raw: dict) -> None:
        """Cross-field checks: anti-windup needs the limits; conditioning needs an integral."""
        aw = section["anti_windup"]
        if aw != "off" and not section["limits"]:
            raise ConfigError(f"controller.anti_windup: {aw!r} needs controller.limits = true")
        if aw == "conditioned" and section["surface"] != "itsmc":
            raise ConfigError(
                "controller.anti_windup: 'conditioned' acts on the surface's integral; "
                f"surface {section['surface']!r} has none (use 'backcalc' or surface 'itsmc')"
            )

    @staticmethod
    def from_config(section: dict) -> SlidingMode:
        return SlidingMode(
            surface=section["surface"],
            switching=section["switching"],
            limits=section["limits"],
            tilt_max=section["tilt_max"],
            anti_windup=section["anti_windup"],
            aw_time=section["aw_time"],
            tilt_yaw=section["tilt_yaw"],
        )

    @staticmethod
    def build_params(section: dict, dtype) -> CommandFilter:
        return CommandFilter(wn=np.asarray(section["wn"], dtype))

    def params(self, cfg) -> ControllerParams:
        return ControllerParams(
            cfg.gains,
            nominal_plant(cfg),
            cfg.controller_leaves.wn,
            limits_of(cfg, self.tilt_max, self.limits),
        )

    @property
    def logged(self) -> tuple[str, ...]:
        """The logged signals: errors, surfaces and, for an adaptive law, ζ1."""
        return ("e", "S", "zeta1") if self._sw.ADAPTIVE else ("e", "S")

    def adaptive_gains(self, cs: ControllerState) -> jax.Array | None:
        """ζ1 of the six channels ``(6, *batch)``; None for a law without adaptive gains."""
        if not self._sw.ADAPTIVE:
            return None
        return cat(cs.st_p.zeta1, cs.st_a.zeta1)

    # --- the laws ------------------------------------------------------------------------------
    @property
    def _surf(self):
        return registry.SURFACES[self.surface]

    @property
    def _sw(self):
        return registry.SWITCHING[self.switching]

    def _position(self, pos, vel, r, dr, ddr, surf_p, st_p: STState, g_p, p, ops):
        """Position loop; returns (u_p (3,), e, de, S, dsurf)."""
        e, de = pos - r[0], vel - dr[0]
        S, corr, dsurf = self._surf(e, de, surf_p, g_p, ops.group(0, 3))
        nominal = position_feedforward(ddr[0], vel, p)
        u = p.m * (nominal + corr + self._sw.output(S, st_p, g_p, ops.group(0, 3)))
        return u, e, de, S, dsurf

    def init(self, x, t, ref, params: ControllerParams, ops: Ops | None = None) -> ControllerState:
        """Memory at time ``t`` for state ``x``: ITSMC integrals set so that S(0) = 0, v = 0,
        ζ1 = ζ1(0), command filter at the initial command with zero rate."""
        ops = self.ops if ops is None else ops
        r, dr, ddr = reference(ref, t, x)
        g_p, g_a = params.gains.split()
        pos, vel, ang, rate = groups(x)
        surf_p = self._surf.init(pos - r[0], vel - dr[0], g_p)
        st_p, st_a = self._sw.init(g_p), self._sw.init(g_a)
        u, *_ = self._position(pos, vel, r, dr, ddr, surf_p, st_p, g_p, params.plant, ops)
        if params.limits is not None:
            u = limit_force(u, params.limits, params.plant.m, params.plant.g, ops)
        _, cmd = attitude_command(u, eq3_yaw(self.tilt_yaw, r, ang))
        ra = cat(cmd, r[1])
        dra = cat(jnp.zeros_like(cmd), dr[1])
        surf_a = self._surf.init(ang - ra, rate - dra, g_a)
        return ControllerState(surf_p, surf_a, st_p, st_a, cmd, jnp.zeros_like(cmd))

    def step(self, cs: ControllerState, x, t, ref, params: ControllerParams, dt, ops: Ops | None = None):
        """One sample: a :class:`~jaxsmc.contracts.ControlOutput` of ``U_k (4,)``, the next memory
        and the signals, all from values at step k; the signals are ``e``, ``de``, ``S``,
        ``zeta1`` ``(6,)`` and the raw attitude command ``att_cmd`` :math:`(\\phi_d, \\theta_d)`
        ``(2,)``; with limits and anti-windup, the actuator's command prepared from ``U_k``
        (``actuator_cmd``, see :meth:`Limits.prepare`)."""
        ops = self.ops if ops is None else ops
        r, dr, ddr = reference(ref, t, x)
        p = params.plant
        g_p, g_a = params.gains.split()
        st_p, st_a = cs.st_p, cs.st_a
        pos, vel, ang, rate = groups(x)
        u, e_p, de_p, S_p, dsurf_p = self._position(pos, vel, r, dr, ddr, cs.surf_p, st_p, g_p, p, ops)
        lim = params.limits
        u_lim = u if lim is None else limit_force(u, lim, p.m, p.g, ops)
        U1, cmd = attitude_command(u_lim, eq3_yaw(self.tilt_yaw, r, ang))

        wn = params.wn
        filt_acc = wn * wn * (cmd - cs.filt_angle) - 2.0 * wn * cs.filt_rate
        ra = cat(cs.filt_angle, r[1])
        dra = cat(cs.filt_rate, dr[1])
        ddra = cat(filt_acc, ddr[1])
        e_a, de_a = ang - ra, rate - dra
        S_a, corr_a, dsurf_a = self._surf(e_a, de_a, cs.surf_a, g_a, ops.group(3, 6))
        nominal_a = ddra + jnp.split(p.c, [3])[1] * rate - coupling(rate, p)
        acc_a = nominal_a + corr_a + self._sw.output(S_a, st_a, g_a, ops.group(3, 6))
        U = cat(U1[None], acc_a / p.f)

        dst_p = self._sw.deriv(S_p, st_p, g_p, ops.group(0, 3))
        dst_a = self._sw.deriv(S_a, st_a, g_a, ops.group(3, 6))
        prepared = None
        if lim is not None and self.anti_windup != "off":
            prepared, U_bar = lim.prepare(U, ops)
            U1_bar, torque_bar = jnp.split(U_bar, [1])
            excess_p = (u_lim * (U1_bar[0] / U1) - u) / p.m
            excess_a = (torque_bar - U[1:]) * p.f
            dsurf_p, dst_p = self._anti_windup(excess_p, dsurf_p, dst_p)
            dsurf_a, dst_a = self._anti_windup(excess_a, dsurf_a, dst_a)
        euler = lambda a, da: a + dt * da  # noqa: E731
        nxt = ControllerState(
            surf_p=jax.tree.map(euler, cs.surf_p, dsurf_p),
            surf_a=jax.tree.map(euler, cs.surf_a, dsurf_a),
            st_p=jax.tree.map(euler, st_p, dst_p),
            st_a=jax.tree.map(euler, st_a, dst_a),
            filt_angle=cs.filt_angle + dt * cs.filt_rate,
            filt_rate=cs.filt_rate + dt * filt_acc,
        )
        signals = dict(e=cat(e_p, e_a), de=cat(de_p, de_a), S=cat(S_p, S_a), att_cmd=cmd)
        if self._sw.ADAPTIVE:
            signals["zeta1"] = self.adaptive_gains(cs)
        return ControlOutput(U, nxt, signals, actuator_cmd=prepared)

    def _anti_windup(self, excess, dsurf, dst):
        r"""Memory derivatives of one group under the anti-windup scheme, given the excess
        :math:`\Delta` ``(3, *batch)`` of realised over commanded acceleration."""
        sat = jnp.abs(excess) > 1e-3  # m/s², rad/s²: above float32 rounding of the realised input
        backcalc = self.aw_time if self.anti_windup == "backcalc" else None
        dst = self._sw.windup(dst, sat, excess, backcalc)
        if self.anti_windup == "conditioned":
            dsurf = dsurf - excess
        return dsurf, dst


registry.register_controller(SlidingMode())

Cascade = SlidingMode
"""The name of the flat layout."""
