r"""What an attack maximises: per-scenario costs of the closed-loop metrics, shape ``(B,)``.

With :math:`e_i` the tracking errors (x, y, z in m) over the valid part of the rollout:

* ``itae``: :math:`\sum_{i \in x,y,z} \sum_k t_k |e_{i,k}|\,\Delta t` (m s²);
* ``ise``: :math:`\sum_{i \in x,y,z} \sum_k e_{i,k}^2\,\Delta t` (m² s);
* ``peak``: :math:`\max_{i \in x,y,z} \max_k |e_{i,k}|` (m);
* ``divergence``: a smooth divergence margin that turns into the time to divergence. With
  :math:`m = \max(\max_{x,y,z}\mathrm{peak}_i / e_{ref},\ \max_{\phi,\theta}\mathrm{peak}_i / a_{ref})`
  (:math:`e_{ref}` = 1.5 m, :math:`a_{ref}` = 0.8 rad, the tuner's safety levels),
  :math:`c = m/(1+m) \in [0, 1)` for a rollout that does not diverge and
  :math:`c = 2 - t_{div}/T \in (1, 2]` for one that does: earlier divergence is worse, and any
  divergence is worse than none;
* ``chatter``: :math:`\frac14\sum_j TV_j / TV_{j,0}`, the chattering index (total variation per
  second of each input) relative to ``tv0``, the index of the nominal run (the preset's own
  disturbance, no mismatch): 1 = as much chattering as the nominal run.

Every cost is a function ``(metrics, scale) -> (B,)``; ``scale`` holds ``tv0`` (4 numbers) and
the horizon ``T``, written into every exported scenario so that a replay computes the same number.
"""

from __future__ import annotations

import jax.numpy as jnp

from .._schema import ConfigError
from ..sim.metrics import Metrics

E_REF = 1.5  # m
A_REF = 0.8  # rad


def itae(m: Metrics, scale: dict):
    return jnp.sum(m.itae[:3], axis=0)


def ise(m: Metrics, scale: dict):
    return jnp.sum(m.ise[:3], axis=0)


def peak(m: Metrics, scale: dict):
    return jnp.max(m.peak_e[:3], axis=0)


def divergence(m: Metrics, scale: dict):
    margin = jnp.maximum(jnp.max(m.peak_e[:3], axis=0) / E_REF, jnp.max(m.peak_e[3:5], axis=0) / A_REF)
    T = scale["T"]
    t_div = jnp.where(m.diverged, m.t_div, T)
    return jnp.where(m.diverged, 2.0 - t_div / T, margin / (1.0 + margin))


def chatter(m: Metrics, scale: dict):
    tv0 = jnp.asarray(scale["tv0"], m.tv_rate.dtype).reshape((4,) + (1,) * (m.tv_rate.ndim - 1))
    return jnp.mean(m.tv_rate / tv0, axis=0)


COSTS = {"itae": itae, "ise": ise, "peak": peak, "divergence": divergence, "chatter": chatter}


def get(name: str):
    """The cost function of ``name``; :class:`ConfigError` naming the known ones otherwise."""
    if name not in COSTS:
        raise ConfigError(f"unknown cost {name!r}; known: {', '.join(COSTS)}")
    return COSTS[name]
