r"""Robust tuning losses (``[robust]`` of the tuning config): the CVaR of a minibatch's scenario
costs, or a min-max loss against a pool of attacked scenarios.

**CVaR.** For scenario costs :math:`c_1 \dots c_B` and level :math:`\alpha`
(Rockafellar and Uryasev),

.. math::
    \mathrm{CVaR}_\alpha(c) = \min_\eta\; \eta + \frac{1}{1-\alpha}\,\frac1B\sum_i (c_i - \eta)_+ ,

minimised by :math:`\eta^\ast = \mathrm{VaR}_\alpha`, the :math:`\alpha`-quantile of the costs. Each
step first rolls the minibatch out with the exact controller to get :math:`\eta^\ast`, then
differentiates :math:`\eta^\ast + (c_i - \eta^\ast)_+/(1-\alpha)` averaged over the batch, whose value is
the minibatch's CVaR and whose gradient at fixed :math:`\eta^\ast` is that of the CVaR
(:math:`\frac{1}{(1-\alpha)B}\sum_{c_i > \eta^\ast} \nabla c_i`, envelope theorem): the mean cost of the
worst :math:`(1-\alpha)` share of the scenarios.

**Min-max.** A pool of ``robust.pool`` points of the disturbance set ``robust.set``
(:mod:`jaxsmc.robust.sets`) is refreshed every ``robust.every`` steps by ``robust.attack_steps``
iterations of the projected gradient attack (:func:`jaxsmc.robust.attack.gradient_attack`) on
``robust.attack_cost`` (the tuning cost, or a cost of :mod:`jaxsmc.robust.costs`) at the current
gains, started from the previous pool (the first from sampled points). The loss, the tuning cost
whatever the attack maximised, is :math:`(1-w)` times the minibatch's mean cost plus
:math:`w` = ``robust.weight`` times the pool's mean cost (the pool alone, :math:`w = 1`, is the
pure min-max; the minibatch keeps the nominal performance in view).

**Selection on an attack** (``robust.select = "attack"``, any mode). Every validation also
attacks the validated gains (:func:`val_worst`: ``robust.val_starts`` starts, the same ones at
every validation, x ``robust.val_iters`` projected-gradient iterations on ``robust.attack_cost``
at the evaluation horizon, exact controller), and the best gains are those of the lowest worst case
among those with no more diverged validation scenarios, chattering within ``cost.chatter_cap``
and a validation cost at most ``robust.slack`` times the starting gains'
(:func:`jaxsmc.tuner.cost.better`): the checkpoint is chosen on what a robust run is for, not on
the nominal validation cost.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from ..batch import evaluate as E
from ..robust import attack as A
from ..robust import costs as C
from ..robust import set_toml
from ..robust import sets as Z
from . import reparam as R
from .cost import make_cost


def cvar_cost(cost, alpha: float):
    """``(metrics, w_chatter, eta) -> (eta + (total - eta)_+ / (1 - alpha), terms)`` of a
    per-scenario tuning cost (:func:`jaxsmc.tuner.cost.make_cost`)."""

    def f(m, w_chatter, eta):
        total, terms = cost(m, w_chatter)
        return eta + jax.nn.relu(total - eta) / (1.0 - alpha), terms

    return f


def value_and_grad(run, u, step, w_c):
    """The robust loss of ``robust.mode`` at ``u`` and its gradient: ``(loss, terms, grad)``."""
    if run.tc.robust.mode == "cvar":
        return _cvar(run, u, step, w_c)
    return _minmax(run, u, step, w_c)


def _cvar(run, u, step, w_c):
    r = run.tc.robust
    T = run.horizon(step)
    sc = run.train_batch(step)
    cost = run.train_cost(T)
    evaluate = run.cache.get(
        ("cvar-eval", T), lambda: E.make_evaluator(run.cfg(T, train=True), sc, run.devices)
    )
    m = evaluate(R.apply(run.cfg(T, train=True), run.params, u), sc)
    total, _ = cost(jax.tree.map(jnp.asarray, m), w_c)
    total = np.asarray(total, np.float64)
    eta = jnp.asarray(np.quantile(total[np.isfinite(total)], r.alpha), w_c.dtype)
    base = run.surrogate_cfg(T)
    grad = run.cache.get(
        ("cvar-grad", T),
        lambda: E.make_value_and_grad(
            base, sc, run.devices, cvar_cost(cost, r.alpha), has_aux=True, n_args=2, wrt=R.FIELDS
        ),
    )
    return run.grad_in_u(base, u, grad, sc, w_c, eta)


@dataclasses.dataclass
class Pool:
    """The attacked scenarios of a min-max run and the attack that refreshes them."""

    dset: Z.DisturbanceSet
    ctx: A.Context
    points: Z.Point | None = None
    refreshed_at: int = -1


def pool(run) -> Pool:
    """The run's pool (made on first use, kept in the run's cache and refreshed in place)."""

    def make():
        r = run.tc.robust
        dset = set_toml.load_set(r.set or None)
        T = run.horizon(0)
        cfg = run.cfg(T, train=True)
        n = run.pad(r.pool)
        ctx = A.Context(cfg, dset, _attack_cost(run, T), _attack_scale(run, T), run.devices, n)
        return Pool(dset, ctx)

    return run.cache.get(("pool",), make)


def _attack_cost(run, T):
    """What the pool's attack maximises at horizon ``T`` (``robust.attack_cost``): the tuning cost,
    or a cost of :mod:`jaxsmc.robust.costs` (its chattering relative to the paper gains' on the
    training split)."""
    return _named_cost(run, run.train_cost(T))


def _named_cost(run, tuning_cost):
    """``robust.attack_cost`` as an attack cost: ``tuning_cost``'s total, or the named cost."""
    name = run.tc.robust.attack_cost
    if name != "tuning":
        return C.get(name)
    return lambda m, scale: tuning_cost(m)[0]


def _scale(norm: dict, T) -> dict:
    """The attack cost's scale: the paper gains' chattering index of ``norm`` and the horizon."""
    return {"tv0": [float(v) for v in norm["chatter"]], "T": T}


VAL_ATTACK_SEED = 9001
"""The validation attack's seed, offset by ``scenarios.seed`` (the pool's starts use another key)."""


def val_worst(run, u) -> float:
    """The worst ``robust.attack_cost`` that the validation attack finds at the gains ``u``
    (module docstring); its starts have a seed of their own, fixed for the run."""
    r, tc = run.tc.robust, run.tc
    T = tc.eval.T

    def make():
        norm = run.norm("val", tc.scenarios.val, T)
        fn, dset = _named_cost(run, make_cost(tc, norm)), set_toml.load_set(r.set or None)
        return A.Context(run.cfg(T), dset, fn, _scale(norm, T), run.devices, run.pad(r.val_starts))

    ctx = run.cache.get(("val-attack",), make)
    ctx.cfg = R.apply(run.cfg(T), run.params, u)
    seed = VAL_ATTACK_SEED + tc.scenarios.seed
    worst, _ = A.gradient_attack(ctx, r.val_iters * ctx.starts, seed=seed, keep=1)
    assert worst.values is not None  # an attack of at least one iteration keeps its worst point
    return float(worst.values[0])


def _attack_scale(run, T) -> dict:
    return _scale(run.norm("train", run.pad(run.tc.scenarios.batch), T, train=True), T)


def refresh(run, u, step) -> Pool:
    """Attack the pool at the gains ``u`` (``robust.attack_steps`` gradient iterations)."""
    r = run.tc.robust
    P = pool(run)
    T = run.horizon(step)
    P.ctx.cfg = R.apply(run.cfg(T, train=True), run.params, u)
    P.ctx.cost, P.ctx.scale = _attack_cost(run, T), _attack_scale(run, T)
    P.ctx._fns = {}  # the cost closes over the horizon's normalisers
    n = P.ctx.starts
    start = P.points
    if start is None:
        key = jax.random.fold_in(jax.random.key(run.tc.scenarios.seed), 77)
        start = Z.sample(P.dset, key, n, P.ctx.cfg.x0.dtype)
    resume = {"iter": 0, "points": start, "worst": A.Worst(n), "history": []}
    worst, _ = A.gradient_attack(P.ctx, r.attack_steps * n, keep=n, resume=resume)
    P.points, P.refreshed_at = worst.points, step
    return P


def _minmax(run, u, step, w_c):
    r = run.tc.robust
    P = pool(run)
    if P.points is None or step - P.refreshed_at >= r.every:
        P = refresh(run, u, step)
    T = run.horizon(step)
    base = run.surrogate_cfg(T)
    grad = run.cache.get(
        ("pool-grad", T),
        lambda: E.make_value_and_grad(
            base,
            P.points,
            run.devices,
            run.train_cost(T),
            has_aux=True,
            n_args=1,
            wrt=R.FIELDS,
            apply=Z.applier(P.dset),
        ),
    )
    loss_p, terms_p, g_p = run.grad_in_u(base, u, grad, jax.tree.map(np.asarray, P.points), w_c)
    w = r.weight
    if w == 1.0:  # the pure min-max: the minibatch is not rolled out
        return loss_p, terms_p, g_p
    loss_t, terms_t, g_t = run.value_and_grad(u, step, w_c, plain=True)
    mix = lambda a, b: (1.0 - w) * a + w * b  # noqa: E731
    return mix(loss_t, loss_p), jax.tree.map(mix, terms_t, terms_p), jax.tree.map(mix, g_t, g_p)
