"""One tuning run's context, :class:`Run`: the simulator configs per horizon, the scenario splits,
the compiled evaluators and gradients (cached), the normalisers and the training gradient.

Every call into the simulator goes through one place: the config is built in :meth:`Run.cfg`, and
the surrogate and forward-mode configs and the rollout are the small functions at the top.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from ..batch import evaluate as E
from ..batch import families
from ..batch import scenarios as S
from ..control import surrogates
from ..sim.adjoint import ForwardMode
from ..sim.built import build, with_horizon
from ..sim.metrics import Metrics
from ..sim.rollout import rollout
from . import reparam as R
from .config import TuneConfig, base_raw, controller_name, tuned_params
from .cost import make_cost, normalizers


def _with_ops(cfg, ops):
    """``cfg`` whose controller uses the derivative rules ``ops`` (a surrogate mode)."""
    return dataclasses.replace(cfg, ops=ops)


def _metrics(cfg, scenarios, adjoint=None) -> Metrics:
    """Metrics of a batch of scenarios, no trajectory stored (``adjoint``: how the rollout is
    differentiated, :mod:`jaxsmc.sim.adjoint`)."""
    return rollout(S.apply(cfg, scenarios), store=False, adjoint=adjoint).metrics


class Cache:
    """What a run builds on first use and keeps: the simulator configs per horizon, the compiled
    evaluators and gradients, the normalisers and the robust cost's attack contexts, each under a
    key of its kind and arguments (``("eval", split, n, T, train)``): things that only save building
    twice, and one piece of state, the min-max run's attacked pool (:class:`jaxsmc.tuner.robust.Pool`,
    refreshed in place every ``robust.every`` steps)."""

    def __init__(self):
        self._items: dict = {}

    def get(self, key: tuple, make: Callable):
        """The item under ``key``, made by ``make()`` the first time."""
        if key not in self._items:
            self._items[key] = make()
        return self._items[key]

    def __getitem__(self, key: tuple):
        return self._items[key]


@dataclasses.dataclass(frozen=True, eq=False)
class Run:
    """One tuning run: the validated tuning config ``tc``, the devices, and what follows from them
    (tuned parameters, scenario family and split keys, the base config built once, the surrogate
    derivatives, the starting point ``u0``), all immutable, plus a :class:`Cache` of what it has
    compiled. ``log`` gets the run's lines."""

    tc: TuneConfig
    devices: list
    log: Callable = print
    params: tuple = dataclasses.field(init=False)
    controller: str = dataclasses.field(init=False)
    spec: Any = dataclasses.field(init=False)
    keys: dict = dataclasses.field(init=False)
    base: Any = dataclasses.field(init=False)
    ops: Any = dataclasses.field(init=False)
    u0: dict = dataclasses.field(init=False)
    cache: Cache = dataclasses.field(init=False, repr=False, compare=False)

    def __post_init__(self):
        tc = self.tc
        raw = base_raw(tc)  # read once; each horizon replaces fields of the config built from it
        derived = {
            "params": tuned_params(tc, raw),
            "controller": controller_name(tc, raw),
            "spec": families.load_spec(tc.scenarios.family),
            "keys": {s: S.split_key(tc.scenarios.seed, s) for s in S.SPLITS},
            "cache": Cache(),
            "base": build(raw),
            "ops": surrogates.make(tc.optim.surrogate),
        }
        for name, value in derived.items():
            object.__setattr__(self, name, value)  # a frozen dataclass sets its derived fields once
        object.__setattr__(self, "u0", R.initial_u(self.cfg(tc.eval.T), self.params))

    def cfg(self, T, train: bool = False):
        """Simulator config at horizon ``T``; ``train``: the training cost's, whose chattering index
        counts from ``cost.chatter_from`` on (see :func:`base_raw`)."""
        chatter_from = self.tc.cost.chatter_from
        tv_from = chatter_from if train and chatter_from > 0 else None
        return self.cache.get(("cfg", T, train), lambda: with_horizon(self.base, T, tv_from))

    def surrogate_cfg(self, T, train: bool = True):
        """:meth:`cfg` with the surrogate derivatives of ``optim.surrogate``: what the gradient
        differentiates."""
        return _with_ops(self.cfg(T, train), self.ops)

    def pad(self, n):
        """``n`` rounded up to a multiple of the device count."""
        return math.ceil(n / len(self.devices)) * len(self.devices)

    def scenarios(self, split, n, start=0):
        return S.sample(self.keys[split], self.spec, n, start=start)

    def evaluate(self, u, split, n, T, train: bool = False) -> Metrics:
        """Exact-controller metrics of ``n`` scenarios of ``split`` (numpy)."""
        cfg = R.apply(self.cfg(T, train), self.params, u)
        sc = self.scenarios(split, self.pad(n))
        fn = self.cache.get(
            ("eval", split, n, T, train), lambda: E.make_evaluator(self.cfg(T, train), sc, self.devices)
        )
        m = jax.tree.map(np.asarray, fn(cfg, sc))
        return jax.tree.map(lambda a: a[..., :n], m)

    def norm(self, split, n, T, train: bool = False):
        return self.cache.get(
            ("norm", split, n, T, train),
            lambda: normalizers(self.evaluate(self.u0, split, n, T, train), self.tc, train),
        )

    def cost_of(self, u, split, n, T) -> dict:
        """Exact-controller cost terms (means, paper-normalised) of ``u`` on a split."""
        m = self.evaluate(u, split, n, T)
        total, terms = make_cost(self.tc, self.norm(split, n, T))(jax.tree.map(jnp.asarray, m))
        return {
            "total": float(jnp.mean(total)),
            **{k: float(jnp.mean(v)) for k, v in terms.items()},
            "failures": int(np.sum(m.diverged)),
        }

    def horizon(self, step):
        return [T for s0, T in self.tc.optim.horizons if step >= s0][-1]

    def train_batch(self, step):
        sc = self.tc.scenarios
        b = self.pad(sc.batch)
        return self.scenarios("train", b, start=(step // sc.reuse) * b)

    def value_and_grad(self, u, step, w_chatter=None, plain: bool = False):
        """Surrogate-mode training loss (mean, with its terms) and its gradient in ``u``;
        ``w_chatter``: the chattering weight (default ``cost.w_chatter``), traced. With
        ``robust.mode`` other than ``"none"`` (and not ``plain``) the robust loss of
        :mod:`jaxsmc.tuner.robust`."""
        w_c = jnp.asarray(
            self.tc.cost.w_chatter if w_chatter is None else w_chatter, jax.tree.leaves(u)[0].dtype
        )
        mode = self.tc.robust.mode
        if mode != "none" and not plain:
            from . import robust

            return robust.value_and_grad(self, u, step, w_c)
        T = self.horizon(step)
        sc = self.train_batch(step)
        cost = self.train_cost(T)
        base = self.surrogate_cfg(T)
        if self.tc.optim.gradient == "forward":
            return self._forward_mode(u, base, sc, cost, T, w_c)
        fn = self.cache.get(
            ("grad", T),
            lambda: E.make_value_and_grad(base, sc, self.devices, cost, has_aux=True, n_args=1, wrt=R.FIELDS),
        )
        return self.grad_in_u(base, u, fn, sc, w_c)

    def train_cost(self, T):
        """The per-scenario training cost at horizon ``T`` (normalised on the training split)."""
        return make_cost(
            self.tc, self.norm("train", self.pad(self.tc.scenarios.batch), T, train=True), train=True
        )

    def grad_in_u(self, base, u, fn, sc, *args):
        """``(loss, terms, d loss / d u)`` of a compiled :func:`jaxsmc.batch.evaluate.make_value_and_grad`
        ``fn`` at ``u`` on ``sc``: its gradient in the config pulled back through the
        reparameterisation."""
        cfg = R.apply(base, self.params, u)
        _, pull = jax.vjp(lambda uu: {f: getattr(R.apply(base, self.params, uu), f) for f in R.FIELDS}, u)
        (loss, terms), g_cfg = fn(cfg, sc, *args)
        (g_u,) = pull(g_cfg)
        return loss, terms, g_u

    def _forward_mode(self, u, base, sc, cost, T, w_c):
        """Forward-mode sensitivities (``jax.jacfwd``: one JVP per tuned scalar, the DiffTune way)."""

        def make():
            def loss(uu, s, w):
                # forward mode cannot go through hand-written VJPs: the adjoint turns them off
                total, terms = cost(_metrics(R.apply(base, self.params, uu), s, ForwardMode()), w)
                return jnp.mean(total), jax.tree.map(jnp.mean, terms)

            def vg(uu, s, w):
                (val, terms) = loss(uu, s, w)
                jac = jax.jacfwd(lambda v: loss(v, s, w)[0])(uu)
                return val, terms, jac

            return jax.jit(vg)

        return self.cache.get(("fwd", T), make)(u, sc, w_c)
