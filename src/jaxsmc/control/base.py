r"""The pieces every quadrotor cascade shares (the controller contract itself is
:class:`jaxsmc.contracts.Controller`): references per channel group, eq. (3)'s attitude command,
the nominal feed-forward, and the tilt and thrust limits of a saturation-aware controller.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from .._math import arcsin_clipped, norm
from .._pytree import pytree_dataclass
from .._schema import Field
from . import references


def like(a, x):
    """Give ``a`` (a reference of shape ``(4,)``) trailing unit axes to broadcast against ``x``."""
    return a.reshape(a.shape + (1,) * (x.ndim - a.ndim))


def cat(*parts):
    """Concatenate along the channel axis, broadcasting the trailing batch axes first."""
    batch = jnp.broadcast_shapes(*(p.shape[1:] for p in parts))
    return jnp.concatenate([jnp.broadcast_to(p, p.shape[:1] + batch) for p in parts])


def reference(ref, t, x):
    """(r, dr, ddr) of the reference at ``t``, each split into position ``(3, ...)`` and yaw
    ``(1, ...)`` parts, broadcasting against the state ``x``."""
    return tuple(tuple(jnp.split(like(a, x), [3])) for a in references.at(ref, t))


def groups(x):
    """Position, velocity, angles and rates of a quadrotor state, each ``(3, ...)``, from one
    unstack (its transpose is one stack of the twelve row cotangents; ``x[i]`` would transpose
    to pads)."""
    r = jnp.unstack(x)
    return tuple(jnp.stack([r[i], r[i + 2], r[i + 4]]) for i in (0, 1, 6, 7))


def attitude_command(u, psid):
    r"""Eq. (3): thrust and desired roll and pitch from the force command :math:`u = (u_x, u_y,
    u_z)` (N) and the yaw reference :math:`\psi_d`:

    .. math::
        U_1 = \lVert u\rVert,\quad
        \phi_d = \arcsin\!\big(\mathrm{clip}((u_x\sin\psi_d - u_y\cos\psi_d)/U_1, -1, 1)\big),\quad
        \theta_d = \arctan\!\big((u_x\cos\psi_d + u_y\sin\psi_d)/u_z\big).
    """
    U1 = norm(u)
    s, c = jnp.sin(psid), jnp.cos(psid)
    ux, uy, uz = jnp.unstack(u)
    phid = arcsin_clipped((ux * s - uy * c) / U1)
    thetad = jnp.arctan((ux * c + uy * s) / uz)
    return U1, jnp.stack([phid, thetad])


def nominal_plant(cfg):
    """The plant model a controller knows: ``cfg.nominal``, or the true plant when none is set."""
    return cfg.plant if cfg.nominal is None else cfg.nominal


def position_feedforward(ddr_p, vel, p):
    r"""The nominal acceleration the position loop asks for, ``(3, ...)`` (m/s²):
    :math:`\ddot r + g\,[i = z] + c_{1..3}\,v`, the reference acceleration with gravity and the
    nominal drag cancelled (eq. 1's translational rows solved for the thrust)."""
    gravity = jnp.stack([0.0 * p.g, 0.0 * p.g, p.g])
    return ddr_p + gravity + jnp.split(p.c, [3])[0] * vel


# --- limits of a real airframe (saturation-aware control) ---------------------------------------

TILT_YAW = ("reference", "measured")

LIMIT_FIELDS = {
    "limits": Field("bool"),
    "tilt_max": Field("real", 0.0, 90.0, True, True),
    "tilt_yaw": Field("str", choices=TILT_YAW),
}
"""``[controller]`` keys every quadrotor cascade shares: ``limits`` (apply the tilt and thrust
limits below; false: the paper's laws exactly), ``tilt_max`` (degrees) and ``tilt_yaw``, the yaw
with which eq. (3) turns the force command into tilt (:func:`eq3_yaw`)."""
LIMIT_DEFAULTS = {"limits": False, "tilt_max": 35.0, "tilt_yaw": "reference"}


def eq3_yaw(which: str, r, ang):
    r"""The yaw of eq. (3): the reference :math:`\psi_d` (``"reference"``, the paper's reading)
    or the measured :math:`\psi` (``"measured"``: the force command is turned into tilt in the frame
    the airframe has, so a yaw error does not rotate it, as PX4's and the Crazyflie's cascades
    do). ``r`` is the reference ``(position (3,), attitude (psi_d,))``, ``ang`` the measured
    :math:`(\phi, \theta, \psi)`."""
    return r[1][0] if which == "reference" else ang[2]


@pytree_dataclass(static=("actuator",))
class Limits:
    """What a saturation-aware controller knows of its limits: the tilt limit (rad), the range of
    the collective thrust :math:`[U_{1,min}, U_{1,max}]` (N) and the actuator (static) with its
    parameters, whose ``realize`` gives the input a command settles to."""

    tilt_max: jax.Array
    U1_min: jax.Array
    U1_max: jax.Array
    actuator: Any
    act_params: Any

    def realize(self, U, ops):
        return self.actuator.realize(U, self.act_params, ops)

    def prepare(self, U, ops):
        """``(cmd, U_bar)``: what the actuator makes of ``U`` (its ``prepare``) and the input
        ``U`` settles to, from one allocation where the actuator shares one
        (``prepare_realized``). A controller returns ``cmd`` as the ``actuator_cmd`` of its
        :class:`~jaxsmc.contracts.ControlOutput`, and the rollout hands it to the actuator as it
        is."""
        return self.actuator.prepare_realized(U, self.act_params, ops)


def limits_of(cfg, tilt_max_deg: float, enabled: bool):
    """The :class:`Limits` of ``cfg``'s actuator as the controller knows it (its nominal
    parameters, ``cfg.nominal_actuator``, where a scenario perturbs the true ones; None when
    ``enabled`` is false). The thrust range is the actuator's ``thrust_range(params)`` (the
    ideal actuator has none: ``[0, inf)``)."""
    if not enabled:
        return None
    dtype = cfg.x0.dtype
    act = cfg.actuator
    ap = cfg.actuator_params if cfg.nominal_actuator is None else cfg.nominal_actuator
    lo, hi = act.thrust_range(ap)
    as_arr = lambda v: jnp.asarray(v, dtype)  # noqa: E731
    return Limits(as_arr(np.radians(tilt_max_deg)), as_arr(lo), as_arr(hi), act, ap)


def limit_force(u, lim: Limits, m, g, ops):
    r"""Tilt and thrust limits of the position loop's force command :math:`u = (u_x, u_y, u_z)`
    (N), with priority to the vertical (as PX4's position controller):

    .. math::
        u_z' = \mathrm{clip}(u_z,\; \max(U_{1,min}, 10^{-3} m g),\; U_{1,max}), \qquad
        h' = h\,\min\!\Big(1,\; \frac{\min(u_z'\tan\vartheta_{max},\;
              \sqrt{U_{1,max}^2 - u_z'^2})}{\lVert h\rVert}\Big)

    for the horizontal part :math:`h = (u_x, u_y)`, so that :math:`\lVert u'\rVert \le U_{1,max}`
    and the tilt of :math:`u'` is at most :math:`\vartheta_{max}`. Returns :math:`u'`."""
    ux, uy, uz = jnp.unstack(u)
    uz = ops.clip(uz, jnp.maximum(lim.U1_min, 1e-3 * m * g), lim.U1_max)
    tiny = jnp.finfo(u.dtype).tiny
    reach = jnp.sqrt(jnp.maximum(lim.U1_max * lim.U1_max - uz * uz, tiny))
    h_max = jnp.minimum(uz * jnp.tan(lim.tilt_max), reach)
    h = jnp.sqrt(ux * ux + uy * uy + tiny)
    # exactly 1 within the limit; h_max / h past it (a quotient that cannot blow up near h = 0)
    scale = h_max / jnp.maximum(h, h_max)
    return jnp.stack([ux * scale, uy * scale, uz])
