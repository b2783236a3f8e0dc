r"""Closed-loop metrics, accumulated step by step in the scan carry (no stored trajectory needed).

With :math:`N_v` valid samples (those before a divergence), :math:`t_k = k\,\Delta t`,
:math:`T_v = N_v\Delta t`, per error channel :math:`e_i` (x, y, z in m; φ, θ, ψ in rad) and per input
:math:`U_j` (N, N m):

* ``rmse``  :math:`\sqrt{\tfrac{1}{N_v}\sum_k e_{i,k}^2}`;
  ``ise`` :math:`\sum_k e_{i,k}^2\Delta t`; ``iae`` :math:`\sum_k |e_{i,k}|\Delta t`;
  ``itae`` :math:`\sum_k t_k |e_{i,k}|\Delta t`; ``peak_e`` :math:`\max_k |e_{i,k}|`.
* ``conv_time``: the first time after which :math:`|e_i|` stays below ``tol`` (default 0.02):
  :math:`(k^\ast + 1)\Delta t` with :math:`k^\ast` the last sample where :math:`|e_i| \ge` tol
  (0 if none). ``converged`` is false when the last valid sample is still outside the tolerance or
  the rollout diverged; ``conv_time`` is then the horizon (a censored value).
* ``tv_rate`` (chattering index): total variation per second,
  :math:`\tfrac{1}{T_c}\sum_{k:\,t_k \ge t_c} |U_{j,k} - U_{j,k-1}|` over the valid samples from
  :math:`t_c` = ``tv_from`` on (default 0: the whole rollout; a later start measures the
  steady-state chattering without the reaching transient), :math:`T_c` their duration.
  ``tv_head``: the variation before :math:`t_c`, :math:`\sum_{k:\,t_k < t_c} |U_{j,k} - U_{j,k-1}|`
  (0 when :math:`t_c = 0`); with it a short rollout estimates a longer one's index (the tail's
  rate continued), see :func:`jaxsmc.tuner.tuning.chatter_estimate`.
* ``hf_share``: share of the input's power above ``cutoff_hz``: energy of :math:`U_j` after a
  second-order high-pass (two cascaded first-order Tustin sections
  :math:`y_k = a(u_k - u_{k-1}) - b\,y_{k-1}`, :math:`a = K/(1+K)`, :math:`b = (1-K)/(1+K)`,
  :math:`K = 2RC/\Delta t`, :math:`RC = 1/(2\pi f_c)`; unit gain at Nyquist) over the energy of
  :math:`U_j - \bar U_j` (Welford variance).
* ``effort``: :math:`\sum_k U_{j,k}^2\Delta t`; ``peak_U``: :math:`\max_k |U_{j,k}|`.
* ``sat_share`` ``(1, *batch)``: share of the valid samples at which the actuator could not give
  the command (its ``saturated`` flag; 0 for an actuator without limits).
* ``diverged``: a state or input became non-finite or some :math:`|x_i|` exceeded the divergence
  bound; ``t_div`` the time of the first such sample (``inf`` if none).

A controller's own extra (None for a controller without one, and then absent from every table):

* ``zeta1_end``: the adaptive switching gain :math:`\zeta_1` of each channel at the last valid
  sample (:meth:`jaxsmc.contracts.Controller.adaptive_gains`). The adaptation (eq. 13) raises it
  while :math:`|S| > \mu`; when sampling keeps :math:`|S|` above :math:`\mu`, it grows for ever
  and the chattering with it, a drift that short rollouts show here long before their chattering
  index does.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from .._pytree import Array, pytree_dataclass


@pytree_dataclass
class MetricParams:
    """tol: convergence tolerance on |e| (m, rad); cutoff_hz: chattering cut-off frequency (Hz);
    tv_from: time from which the chattering index counts (s)."""

    tol: Array
    cutoff_hz: Array
    tv_from: Array


class Accumulator(NamedTuple):
    n: jax.Array  # valid samples
    ise: jax.Array  # (6,)
    iae: Array
    itae: Array
    peak_e: Array
    last_bad: jax.Array  # (6,) index of the last sample with |e| >= tol, -1 if none
    tv: jax.Array  # (4,)
    n_tv: jax.Array  # valid samples counted in tv (those with t >= tv_from)
    tv_head: jax.Array  # (4,) variation of the samples before tv_from
    effort: Array
    peak_U: Array
    U_prev: Array
    hp1: jax.Array  # high-pass stage outputs (4,)
    hp2: Array
    hp_energy: Array
    mean: jax.Array  # Welford mean and M2 of U (4,)
    m2: Array
    n_sat: jax.Array  # valid samples at which the actuator saturated


class Metrics(NamedTuple):
    rmse: Array
    ise: Array
    iae: Array
    itae: Array
    peak_e: Array
    conv_time: Array
    converged: Array
    tv_rate: Array
    tv_head: Array
    hf_share: Array
    effort: Array
    peak_U: Array
    diverged: Array
    t_div: Array
    sat_share: Array
    zeta1_end: Array | None = None


ERROR_CHANNELS = ("x", "y", "z", "phi", "theta", "psi")
INPUT_CHANNELS = ("U1", "U2", "U3", "U4")


def init(U0, dtype) -> Accumulator:
    """Empty accumulator; ``U0`` (shape ``(4, *batch)``) is the first input, which sets the batch."""
    batch = U0.shape[1:]
    z6 = jnp.zeros((6,) + batch, dtype)
    z4 = jnp.zeros((4,) + batch, dtype)
    return Accumulator(
        n=jnp.zeros(batch, dtype),
        ise=z6,
        iae=z6,
        itae=z6,
        peak_e=z6,
        last_bad=jnp.full((6,) + batch, -1.0, dtype),
        tv=z4,
        n_tv=jnp.zeros(batch, dtype),
        tv_head=z4,
        effort=z4,
        peak_U=z4,
        U_prev=U0,
        hp1=z4,
        hp2=z4,
        hp_energy=z4,
        mean=z4,
        m2=z4,
        n_sat=jnp.zeros(batch, dtype),
    )


def update(acc: Accumulator, k, t, e, U, valid, mp: MetricParams, dt, saturated=None) -> Accumulator:
    """Fold sample k (time t, errors e (6,), inputs U (4,), the actuator's ``saturated`` flag or None)
    in; a non-``valid`` sample changes nothing."""
    ae = jnp.abs(e)
    K = 2.0 / (2.0 * jnp.pi * mp.cutoff_hz * dt)
    a, b = K / (1.0 + K), (1.0 - K) / (1.0 + K)
    dU = U - acc.U_prev
    hp1 = a * dU - b * acc.hp1
    hp2 = a * (hp1 - acc.hp1) - b * acc.hp2
    n = acc.n + 1.0
    counted = t >= mp.tv_from
    delta = U - acc.mean
    mean = acc.mean + delta / n
    new = Accumulator(
        n=n,
        ise=acc.ise + e * e * dt,
        iae=acc.iae + ae * dt,
        itae=acc.itae + t * ae * dt,
        peak_e=jnp.maximum(acc.peak_e, ae),
        last_bad=jnp.where(ae >= mp.tol, k, acc.last_bad),
        tv=acc.tv + jnp.where(counted, jnp.abs(dU), 0.0),
        n_tv=acc.n_tv + counted.astype(acc.n_tv.dtype),
        tv_head=acc.tv_head + jnp.where(counted, 0.0, jnp.abs(dU)),
        effort=acc.effort + U * U * dt,
        peak_U=jnp.maximum(acc.peak_U, jnp.abs(U)),
        U_prev=U,
        hp1=hp1,
        hp2=hp2,
        hp_energy=acc.hp_energy + hp2 * hp2,
        mean=mean,
        m2=acc.m2 + delta * (U - mean),
        n_sat=acc.n_sat if saturated is None else acc.n_sat + saturated.astype(acc.n_sat.dtype),
    )
    return jax.tree.map(lambda a, b: jnp.where(valid, a, b), new, acc)


def finalize(acc: Accumulator, diverged, t_div, dt, zeta1=None) -> Metrics:
    """Turn the accumulator and the final adaptive gain ``zeta1`` ``(6, *batch)`` (None for a
    controller without one) into :class:`Metrics` (formulas in the module docstring)."""
    n = jnp.maximum(acc.n, 1.0)
    Tv = n * dt
    still_out = acc.last_bad >= acc.n - 1.0
    converged = ~still_out & ~diverged
    conv_time = jnp.where(converged, (acc.last_bad + 1.0) * dt, Tv)
    return Metrics(
        rmse=jnp.sqrt(acc.ise / Tv),
        ise=acc.ise,
        iae=acc.iae,
        itae=acc.itae,
        peak_e=acc.peak_e,
        conv_time=conv_time,
        converged=converged,
        tv_rate=acc.tv / (jnp.maximum(acc.n_tv, 1.0) * dt),
        tv_head=acc.tv_head,
        hf_share=acc.hp_energy / jnp.maximum(acc.m2, jnp.finfo(acc.m2.dtype).tiny),
        effort=acc.effort,
        peak_U=acc.peak_U,
        diverged=diverged,
        t_div=t_div,
        sat_share=(acc.n_sat / n)[None],
        zeta1_end=zeta1,
    )
