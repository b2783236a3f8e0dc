r"""Four rotors: thrust and drag torque, the mixer, allocation with desaturation, and motor lag.

Rotor :math:`i` spins at :math:`\omega_i` (rad/s) and gives thrust :math:`T_i = k_f\,\omega_i^2` (N)
along the body :math:`z` axis and a drag torque :math:`k_m\,\omega_i^2` (N m) about it.

Geometry (body frame: :math:`x` forward, :math:`y` left, :math:`z` up). Rotor :math:`i` sits at
:math:`(p_{x,i}, p_{y,i}) = \ell(\cos\alpha_i, \sin\alpha_i)` with arm :math:`\ell` (m, centre to
rotor axis) and

* ``x`` layout: :math:`\alpha = (45°, -45°, -135°, 135°)` (front left, front right, back right,
  back left; RotorPy's numbering);
* ``+`` layout: :math:`\alpha = (0°, -90°, 180°, 90°)` (front, right, back, left).

Spin :math:`s_i = \pm 1`, default :math:`s = (1, -1, 1, -1)`: :math:`s_i = +1` for a rotor turning
clockwise seen from above, i.e. about :math:`-z`. Its drag torque on the body is then
:math:`+s_i k_m\omega_i^2` about :math:`z`, and the rotors' net speed about :math:`-z` is

.. math::  \Omega_r = \textstyle\sum_i s_i\,\omega_i = \omega_1 - \omega_2 + \omega_3 - \omega_4,

the sign with which :math:`\Omega_r` enters the gyroscopic terms :math:`+b_1\Omega_r\dot\theta`,
:math:`-b_2\Omega_r\dot\phi` of eq. (1) (rotor angular momentum :math:`-J_r\Omega_r e_z`).

Mixer: :math:`U = M\,T` with :math:`\kappa = k_m/k_f` (m)

.. math::
    U_1 = \textstyle\sum_i T_i,\quad U_2 = \sum_i p_{y,i} T_i,\quad U_3 = -\sum_i p_{x,i} T_i,
    \quad U_4 = \kappa \sum_i s_i T_i.

The four rows of :math:`M` are orthogonal in both layouts, so the allocation is
:math:`T = M^{-1} U = M^\top \mathrm{diag}(1/\lVert M_j\rVert^2)\, U`.

Shapes: per-rotor arrays are ``(4, *batch)``, wrenches ``(4, *batch)``, batch axes trailing.
"""

from __future__ import annotations

import functools
import math
from typing import cast

import jax
import jax.numpy as jnp

from .._pytree import Array, pytree_dataclass
from ..control.surrogates import EXACT, Ops

LAYOUTS = {"x": (45.0, -45.0, -135.0, 135.0), "+": (0.0, -90.0, 180.0, 90.0)}
DESATURATIONS = ("clip", "crazyflie", "sequential")
SPIN = (1.0, -1.0, 1.0, -1.0)


@pytree_dataclass
class RotorParams:
    """Rotor parameters (every field a leaf; scalars or per-scenario arrays).

    Attributes:
        kf: thrust coefficient, N/(rad/s)².  km: drag-torque coefficient, N m/(rad/s)².
        arm: centre to rotor axis, m.  w_min, w_max: rotor speed limits, rad/s.
        tau_up, tau_down: motor time constants when speeding up and slowing down, s.
    """

    kf: Array
    km: Array
    arm: Array
    w_min: Array
    w_max: Array
    tau_up: Array
    tau_down: Array

    @property
    def T_min(self) -> jax.Array:
        """Per-rotor thrust limits :math:`k_f\\omega_{min}^2`, N."""
        return self.kf * self.w_min * self.w_min

    @property
    def T_max(self) -> jax.Array:
        return self.kf * self.w_max * self.w_max


def geometry(layout: str, arm):
    """Rotor positions ``(px, py)``, each a tuple of four arrays (m)."""
    a = [math.radians(v) for v in LAYOUTS[layout]]
    return tuple(arm * math.cos(v) for v in a), tuple(arm * math.sin(v) for v in a)


def _rows(layout: str, p: RotorParams, spin=SPIN):
    """The rows of :math:`M` as tuples of four coefficients, and their squared norms."""
    px, py = geometry(layout, p.arm)
    kappa = p.km / p.kf
    rows = (
        (1.0, 1.0, 1.0, 1.0),
        py,
        tuple(-v for v in px),
        tuple(s * kappa for s in spin),
    )
    norms = tuple(sum(c * c for c in r) for r in rows)
    return rows, norms


def mix(T, layout: str, p: RotorParams, spin=SPIN) -> jax.Array:
    """Wrench :math:`U = M\\,T` ``(4, *batch)`` of rotor thrusts ``T (4, *batch)``."""
    rows, _ = _rows(layout, p, spin)
    Ts = jnp.unstack(T)
    return jnp.stack([sum(c * t for c, t in zip(r, Ts)) for r in rows])


def _columns(U, layout: str, p: RotorParams, spin=SPIN):
    """Per rotor, the thrust of each wrench component: ``cols[j][i]`` = :math:`(M^{-1})_{ij} U_j`."""
    rows, norms = _rows(layout, p, spin)
    w = [u / n for u, n in zip(jnp.unstack(U), norms)]
    return [[rows[j][i] * w[j] for i in range(4)] for j in range(4)]


def allocate(U, layout: str, p: RotorParams, spin=SPIN) -> jax.Array:
    """Rotor thrusts :math:`T = M^{-1} U` ``(4, *batch)`` that give the wrench ``U`` exactly
    (with no limits)."""
    cols = _columns(U, layout, p, spin)
    return jnp.stack([sum(c[i] for c in cols) for i in range(4)])


def _max4(T):
    """Largest of four per-rotor arrays, ``(*batch)``. Pairwise maxima, not ``jnp.max``: the
    derivative of a reduction divides by the count of entries equal to the result, which a fused
    backward pass that recomputes the entries in float32 can find to be zero (NaN gradients,
    seen in tuning)."""
    return functools.reduce(jnp.maximum, T)


def _min4(T):
    return functools.reduce(jnp.minimum, T)


def desaturate(U, scheme: str, layout: str, p: RotorParams, spin=SPIN, ops: Ops = EXACT) -> jax.Array:
    r"""Rotor thrusts within :math:`[T_{min}, T_{max}]` for the wrench ``U`` (4, *batch), N.

    Where :math:`M^{-1}U` is within the limits every scheme returns it (the wrench exactly).
    Otherwise:

    * ``clip``: each rotor's thrust clipped to its limits (the wrench is distorted in every axis);
    * ``crazyflie``: the Crazyflie firmware's cap (``power_distribution_quadrotor.c``): if a rotor
      exceeds :math:`T_{max}`, all four are lowered by the excess (collective thrust is given up
      for attitude), then clipped;
    * ``sequential``: priorities in the spirit of PX4's sequential desaturation
      (``ControlAllocationSequentialDesaturation``): roll and pitch torque first, then collective
      thrust, then yaw. The roll/pitch part :math:`T_{rp} = M^{-1}(U_1, U_2, U_3, 0)` is scaled
      about its mean until its spread fits :math:`T_{max} - T_{min}`; the collective is shifted
      by the least amount that brings every rotor into range; the yaw part
      :math:`M^{-1}(0,0,0,U_4)` is added scaled by the largest :math:`\alpha \in [0, 1]` that keeps
      every rotor in range.

    ``ops`` chooses the clips' derivatives: exact, or (``ste``, ``smooth``) those of a smooth clip
    (:meth:`jaxsmc.control.surrogates.Ops.clip`) so that a gradient sees the limits.
    """
    return desaturate_flagged(U, scheme, layout, p, spin, ops)[0]


def desaturate_flagged(U, scheme: str, layout: str, p: RotorParams, spin=SPIN, ops: Ops = EXACT, core=None):
    """:func:`desaturate` and whether it had to change the command, ``(T (4, *batch), (*batch) bool)``."""
    return desaturate_all(U, scheme, layout, p, spin, ops, core)[:2]


def realized(U, scheme: str, layout: str, p: RotorParams, spin=SPIN, ops: Ops = EXACT, core=None):
    """The wrench :math:`M\\,T` of the desaturated thrusts, ``(4, *batch)``. For ``sequential`` it is
    read off the scheme's steps, :math:`(4c, f U_2, f U_3, \alpha U_4)` (the roll/pitch scale
    :math:`f`, collective :math:`c`, yaw share :math:`\alpha`), which the mixer of its thrusts gives
    up to rounding."""
    return desaturate_all(U, scheme, layout, p, spin, ops, core)[2]


def desaturate_all(U, scheme: str, layout: str, p: RotorParams, spin=SPIN, ops: Ops = EXACT, core=None):
    """``(T, saturated, wrench)`` of :func:`desaturate_flagged` and :func:`realized` at once;
    ``core`` replaces :func:`sequential` (the same function with another derivative,
    :mod:`jaxsmc._xla.desaturation_vjp`)."""
    lo, hi = p.T_min, p.T_max
    lo4, hi4 = (jnp.broadcast_to(v, U.shape[1:]) for v in (lo, hi))
    clip = lambda T: ops.clip(jnp.stack(T), lo4, hi4)  # noqa: E731
    cols = _columns(U, layout, p, spin)
    if scheme in ("clip", "crazyflie"):
        T = [sum(c[i] for c in cols) for i in range(4)]
        if scheme == "crazyflie":
            excess = jnp.maximum(_max4(T) - hi, 0.0)
            T = [t - excess for t in T]
        T_in = clip(T)
        return T_in, (_min4(T) < lo) | (_max4(T) > hi), mix(T_in, layout, p, spin)
    if scheme != "sequential":
        raise ValueError(f"unknown desaturation {scheme!r}; known: {', '.join(DESATURATIONS)}")
    # T_i = c + d_i + alpha y_i: collective c (U1/4 as commanded), roll/pitch part d (zero mean over
    # the rotors), yaw part y_i = s_i q, q = U4 / (4 kappa), the same size on every rotor
    mean = cols[0][0]
    d = [cols[1][i] + cols[2][i] for i in range(4)]
    q = cols[3][0] * spin[0]  # U4 / (4 kappa)
    T, c, f, alpha = (sequential if core is None else core)(mean, d, q, lo, hi, spin)
    over = _max4(d) - _min4(d) > hi - lo
    U1, U2, U3, U4 = jnp.unstack(U)
    wrench = jnp.stack([4.0 * c, U2 * f, U3 * f, U4 * alpha])
    return clip(T), over | (c != mean) | (alpha < 1), wrench


def sequential(mean, d, q, lo, hi, spin=SPIN):
    r"""The sequential scheme on the allocation's parts: collective :math:`c_0` = ``mean``
    (:math:`U_1/4`), roll/pitch part ``d`` (four arrays, zero mean), yaw size ``q``
    (:math:`U_4/4\kappa`), thrust limits ``lo``, ``hi``. Returns the thrusts before the final
    clip (four arrays), the collective :math:`c`, the roll/pitch scale :math:`f` and the yaw share
    :math:`\alpha` (see :func:`desaturate`)."""
    d_hi, d_lo = _max4(d), _min4(d)
    room = hi - lo
    over = d_hi - d_lo > room
    shrink = room / jnp.where(over, d_hi - d_lo, 1.0)  # roll and pitch scaled, their ratio kept
    d = [jnp.where(over, v * shrink, v) for v in d]
    d_hi, d_lo = jnp.where(over, d_hi * shrink, d_hi), jnp.where(over, d_lo * shrink, d_lo)
    c = jnp.clip(mean, lo - d_lo, hi - d_hi)  # the least change of thrust that fits
    T = [c + v for v in d]
    up = [i for i in range(4) if spin[i] > 0]
    down = [i for i in range(4) if spin[i] < 0]
    # headroom of the rotors the yaw part raises and lowers, for either sign of q
    pos = _min4([hi - T[i] for i in up] + [T[i] - lo for i in down])
    neg = _min4([T[i] - lo for i in up] + [hi - T[i] for i in down])
    size = jnp.abs(q)
    share = jnp.clip(jnp.where(q > 0, pos, neg) / jnp.where(size > 0, size, 1.0), 0.0, 1.0)
    alpha = jnp.where(size > 0, share, 1.0)
    yaw = alpha * q
    T = [t + s * yaw for t, s in zip(T, spin)]
    return T, c, jnp.where(over, shrink, 1.0), alpha


def speeds(T, p: RotorParams) -> jax.Array:
    r"""Rotor speeds :math:`\omega = \sqrt{T/k_f}` for thrusts within the limits (rad/s); the
    square root is guarded at 0 so its derivative stays finite."""
    tiny = jnp.finfo(T.dtype).tiny
    return jnp.sqrt(jnp.maximum(T / p.kf, tiny))


def lag(w, w_cmd, p: RotorParams, h) -> jax.Array:
    r"""First-order motor lag :math:`\tau\dot\omega = \omega_{cmd} - \omega` over a step ``h`` with
    :math:`\omega_{cmd}` held, discretised exactly:
    :math:`\omega^+ = \omega_{cmd} + (\omega - \omega_{cmd})\,e^{-h/\tau}`, with
    :math:`\tau = \tau_{up}` when speeding up and :math:`\tau_{down}` when slowing down."""
    decay = jnp.where(w_cmd >= w, jnp.exp(-h / p.tau_up), jnp.exp(-h / p.tau_down))
    return w_cmd + (w - w_cmd) * decay


def Omega_r(w, spin=SPIN) -> jax.Array:
    r""":math:`\Omega_r = \sum_i s_i\omega_i` ``(*batch)``, rad/s."""
    # sum() from 0, as written: the program the rotor presets' figures were measured with
    return cast(jax.Array, sum(s * v for s, v in zip(spin, jnp.unstack(w))))
