r"""The tuning cost.

Cost of one scenario, every term normalised by its mean under the starting (paper) gains on a fixed
reference batch of training scenarios at the same horizon, so 1.0 means "as good as the paper":

.. math::
    J = w_p \frac{P}{P_0} + w_a \frac{A}{A_0} + w_c \frac{1}{4}\sum_j \frac{TV_j}{TV_{j,0}}
        + w_e \frac{1}{4}\sum_j \frac{E_j}{E_{j,0}}
        + w_\zeta \frac{1}{6}\sum_i \frac{\zeta_{1,i}(T)}{\zeta_{1,i,0}(T)}
        + w_s\Big(\sigma\big(\tfrac{\max_{x,y,z} \mathrm{peak}_i - e_{safe}}{0.1\,e_{safe}}\big)
        + \sigma\big(\tfrac{\max_{\phi,\theta} \mathrm{peak}_i - a_{safe}}{0.1\,a_{safe}}\big)
        + [\text{diverged}]\Big)

with every term passed through :func:`soft_cap` (``cost.term_cap``: linear up to 10, i.e. 10
times the paper's value, logarithmic above), :math:`\sigma` = softplus, :math:`P = \sum_{x,y,z}`
ISE (or ITAE), :math:`A` the same over φ, θ, ψ, :math:`TV_j` the chattering index (total
variation per second), :math:`E_j` the effort of input j and
:math:`\zeta_{1,i}(T)` the adaptive switching gain at the end of the rollout (0 for a controller
without one; ``w_adapt``: its drift, eq. 13, makes the chattering of a long run grow although a
short one looks calm). The
reported *tracking cost* is :math:`(w_p P/P_0 + w_a A/A_0)/(w_p + w_a)`.

In training, with ``cost.chatter_from`` :math:`= t_c > 0`, :math:`TV_j` is the evaluation
horizon's index estimated from the short rollout (:func:`chatter_estimate`): the variation before
:math:`t_c` (the reaching transient) plus the rate after it continued to ``eval.T``. A 2 s
rollout's own index is mostly transient; a 20 s one's is mostly the steady-state chattering. The
validation and the held-out table use the evaluation config's index (whole rollout by default).

With ``cost.chatter_cap`` :math:`> 0` the chattering is a constraint on validation: the best gains
are the feasible ones (validation chattering at most the cap) of lowest cost (:func:`better`), and with
``cost.dual_rate`` :math:`> 0` the weight :math:`w_c` is its multiplier, raised or lowered after
every validation by :func:`dual_step`.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from ..sim.metrics import Metrics
from .config import TuneConfig, TuningError


def chatter_estimate(m: Metrics, t_from: float, T_eval: float) -> jax.Array:
    r"""Chattering index of a rollout of ``T_eval`` seconds, estimated from a shorter one measured
    with ``metrics.tv_from`` :math:`= t_c` (shape ``(4, *batch)``):

    .. math:: \widehat{TV}_j = \frac{TV_{j,[0,t_c)} + (T_{eval} - t_c)\,\overline{TV}_{j,[t_c,T)}}{T_{eval}}

    (``tv_head`` plus ``tv_rate`` continued). Exact when the rate after :math:`t_c` is steady;
    equal to ``tv_rate`` when :math:`t_c = 0`."""
    return jnp.asarray(m.tv_head + (T_eval - t_from) * m.tv_rate) / T_eval


def _raw_terms(m: Metrics, tc: TuneConfig, train: bool = False) -> dict:
    c = tc.cost
    t_c = c.chatter_from
    chatter = chatter_estimate(m, t_c, tc.eval.T) if train and t_c > 0 else m.tv_rate
    tr = m.ise if c.tracking == "ise" else m.itae
    peak = jnp.max(m.peak_e[:3], axis=0)
    tilt = jnp.max(m.peak_e[3:5], axis=0)  # roll and pitch errors: the thrust law is singular at 90°
    safety = (
        jax.nn.softplus((peak - c.e_safe) / (0.1 * c.e_safe))
        + jax.nn.softplus((tilt - c.a_safe) / (0.1 * c.a_safe))
        + m.diverged.astype(peak.dtype)
    )
    return {
        "position": jnp.sum(tr[:3], axis=0),
        "attitude": jnp.sum(tr[3:], axis=0),
        "chatter": chatter,
        "effort": m.effort,
        "adapt": jnp.zeros_like(m.peak_e) if m.zeta1_end is None else m.zeta1_end,
        "safety": safety,
    }


def soft_cap(t, cap: float):
    r"""A normalised term, linear up to ``cap`` and logarithmic above (0: no cap):
    :math:`t` for :math:`t \le c`, :math:`c\,(1 + \ln(t/c))` above; continuous with its slope.
    A scenario that diverges, or nearly, has terms thousands of times the paper's over its valid
    part; uncapped they dominate the batch mean and its gradient, which then says nothing about
    the other scenarios."""
    if not cap:
        return t
    return jnp.where(t <= cap, t, cap * (1.0 + jnp.log(jnp.maximum(t, cap) / cap)))


def make_cost(tc: TuneConfig, norm: dict, train: bool = False) -> Callable:
    """Per-scenario cost ``(metrics, w_chatter=None) -> (total (B,), terms)`` normalised by
    ``norm``; ``w_chatter`` (may be traced) replaces ``cost.w_chatter``: the multiplier of the
    chattering constraint in training (see :func:`dual_step`). ``train``: the training cost, whose
    chattering is :func:`chatter_estimate`'s when ``cost.chatter_from`` > 0."""
    c = tc.cost

    def cost(m: Metrics, w_chatter=None):
        w_c = c.w_chatter if w_chatter is None else w_chatter
        t = _raw_terms(m, tc, train)
        terms = {
            "position": t["position"] / norm["position"],
            "attitude": t["attitude"] / norm["attitude"],
            "chatter": jnp.mean(t["chatter"] / norm["chatter"][:, None], axis=0),
            "effort": jnp.mean(t["effort"] / norm["effort"][:, None], axis=0),
            "adapt": jnp.mean(t["adapt"] / norm["adapt"][:, None], axis=0),
            "safety": t["safety"],
        }
        k = {
            n: soft_cap(terms[n], c.term_cap)
            for n in ("position", "attitude", "chatter", "effort", "adapt", "safety")
        }
        total = (
            c.w_position * k["position"]
            + c.w_attitude * k["attitude"]
            + w_c * k["chatter"]
            + c.w_effort * k["effort"]
            + c.w_adapt * k["adapt"]
            + c.w_safety * k["safety"]
        )
        wt = c.w_position + c.w_attitude
        terms["tracking"] = (c.w_position * terms["position"] + c.w_attitude * terms["attitude"]) / wt
        return total, terms

    return cost


def normalizers(m: Metrics, tc: TuneConfig, train: bool = False) -> dict:
    """Means of the raw terms under the starting gains (never zero), over the scenarios that did
    not diverge; :class:`TuningError` if they all did (there is no scale to normalise by)."""
    ok = ~np.asarray(m.diverged)
    if not ok.any():
        raise TuningError(
            f"the starting gains diverge on all {ok.size} reference scenarios (the "
            f"earliest at t = {float(np.min(np.asarray(m.t_div))):.3g} s), so the cost "
            "has no scale to normalise by; start from gains that stabilise the loop "
            "(base.gains = FILE, or --gains FILE)"
        )
    t = jax.tree.map(np.asarray, _raw_terms(m, tc, train))
    mean = lambda a: np.maximum(np.mean(a[..., ok], axis=-1), 1e-12)  # noqa: E731
    return {
        "position": float(mean(t["position"])),
        "attitude": float(mean(t["attitude"])),
        "chatter": mean(t["chatter"]),
        "effort": mean(t["effort"]),
        "adapt": mean(t["adapt"]),
    }


def better(v: dict, best: dict | None, cap: float = 0.0, limit: float | None = None) -> bool:
    """Validation order: fewer diverged scenarios first, then (with a chattering cap) the smaller
    excess of chattering over the cap, then the lower total cost. With ``limit`` (the robust
    selection, ``robust.select = "attack"``; ``v`` then has ``worst``, the validation attack's worst
    cost): after the chattering, the smaller excess of the total cost over ``limit``, then the lower
    worst case."""

    def key(r):
        chatter = max(0.0, r["chatter"] - cap) if cap else 0.0
        if limit is None:
            return (r["failures"], chatter, r["total"])
        return (r["failures"], chatter, max(0.0, r["total"] - limit), r["worst"])

    return best is None or key(v) < key(best)


def dual_step(w: float, chatter: float, tc: TuneConfig) -> float:
    r"""Multiplier update of the chattering constraint :math:`TV/TV_0 \le` ``chatter_cap`` on
    validation (exact controller, evaluation horizon): exponentiated dual ascent
    :math:`w \leftarrow w\,\exp(\kappa\,(TV/(TV_0\,\text{cap}) - 1))`, :math:`\kappa` = ``dual_rate``,
    kept within 1/100 and 100 times ``cost.w_chatter``. Short training rollouts cannot see the
    chattering of a long one; the validation can, and the multiplier carries it into the gradient."""
    c = tc.cost
    if not c.dual_rate:
        return w
    lo, hi = math.log(0.01 * c.w_chatter), math.log(100.0 * c.w_chatter)
    if not math.isfinite(chatter):
        return float(math.exp(hi))
    log_w = math.log(w) + c.dual_rate * (chatter / c.chatter_cap - 1.0)
    return float(math.exp(min(max(log_w, lo), hi)))
