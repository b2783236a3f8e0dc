"""One tuning run's context, :class:`Run`: the simulator configs per horizon, the scenario splits,
the compiled evaluators and gradients (cached), the normalisers and the training gradient.

Every call into the simulator goes through one place: the config is built in :meth:`Run.cfg`, and
the surrogate and forward-mode configs and the rollout are the small functions at the top.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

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
from .config import base_raw, controller_name, tuned_params
from .cost import make_cost, normalizers


def _with_ops(cfg, ops):
    """``cfg`` whose controller uses the derivative rules ``ops`` (a surrogate mode)."""
    return dataclasses.replace(cfg, ops=ops)


def _metrics(cfg, scenarios, adjoint=None) -> Metrics:
    """Metrics of a batch of scenarios, no trajectory stored (``adjoint``: how the rollout is
    differentiated, :mod:`jaxsmc.sim.adjoint`)."""
    return rollout(S.apply(cfg, scenarios), store=False, adjoint=adjoint).metrics


@dataclasses.dataclass
class Run:
    """Everything one tuning run needs, built from a validated tuning config ``tc``."""

    tc: dict
    devices: list
    log: Callable = print

    def __post_init__(self):
        tc = self.tc
        self.params = tuned_params(tc)
        self.controller = controller_name(tc)
        self.spec = families.load_spec(tc["scenarios"]["family"])
        seed = tc["scenarios"]["seed"]
        self.keys = {s: S.split_key(seed, s) for s in S.SPLITS}
        self._cfgs, self._grads, self._evals, self._norms = {}, {}, {}, {}
        self.base = build(base_raw(tc))  # read once; each horizon replaces fields of it
        self.ops = surrogates.make(tc["optim"]["surrogate"])
        self.u0 = R.initial_u(self.cfg(tc["eval"]["T"]), self.params)

    def cfg(self, T, train: bool = False):
        """Simulator config at horizon ``T``; ``train``: the training cost's, whose chattering index
        counts from ``cost.chatter_from`` on (see :func:`base_raw`)."""
        if (T, train) not in self._cfgs:
            chatter_from = self.tc["cost"]["chatter_from"]
            tv_from = chatter_from if train and chatter_from > 0 else None
            self._cfgs[T, train] = with_horizon(self.base, T, tv_from)
        return self._cfgs[T, train]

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
        key = (split, n, T, train)
        sc = self.scenarios(split, self.pad(n))
        if key not in self._evals:
            self._evals[key] = E.make_evaluator(self.cfg(T, train), sc, self.devices)
        m = jax.tree.map(np.asarray, self._evals[key](cfg, sc))
        return jax.tree.map(lambda a: a[..., :n], m)

    def norm(self, split, n, T, train: bool = False):
        key = (split, n, T, train)
        if key not in self._norms:
            self._norms[key] = normalizers(self.evaluate(self.u0, split, n, T, train), self.tc, train)
        return self._norms[key]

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
        return [T for s0, T in self.tc["optim"]["horizons"] if step >= s0][-1]

    def train_batch(self, step):
        sc = self.tc["scenarios"]
        b = self.pad(sc["batch"])
        return self.scenarios("train", b, start=(step // sc["reuse"]) * b)

    def value_and_grad(self, u, step, w_chatter=None, plain: bool = False):
        """Surrogate-mode training loss (mean, with its terms) and its gradient in ``u``;
        ``w_chatter``: the chattering weight (default ``cost.w_chatter``), traced. With
        ``robust.mode`` other than ``"none"`` (and not ``plain``) the robust loss of
        :mod:`jaxsmc.tuner.robust`."""
        w_c = jnp.asarray(
            self.tc["cost"]["w_chatter"] if w_chatter is None else w_chatter, jax.tree.leaves(u)[0].dtype
        )
        mode = self.tc["robust"]["mode"]
        if mode != "none" and not plain:
            from . import robust

            return robust.value_and_grad(self, u, step, w_c)
        T = self.horizon(step)
        sc = self.train_batch(step)
        cost = self.train_cost(T)
        base = self.surrogate_cfg(T)
        if self.tc["optim"]["gradient"] == "forward":
            return self._forward_mode(u, base, sc, cost, T, w_c)
        if T not in self._grads:
            self._grads[T] = E.make_value_and_grad(
                base, sc, self.devices, cost, has_aux=True, n_args=1, wrt=R.FIELDS
            )
        return self.grad_in_u(base, u, self._grads[T], sc, w_c)

    def train_cost(self, T):
        """The per-scenario training cost at horizon ``T`` (normalised on the training split)."""
        return make_cost(
            self.tc, self.norm("train", self.pad(self.tc["scenarios"]["batch"]), T, train=True), train=True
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
        key = ("fwd", T)
        if key not in self._grads:

            def loss(uu, s, w):
                # forward mode cannot go through hand-written VJPs: the adjoint turns them off
                total, terms = cost(_metrics(R.apply(base, self.params, uu), s, ForwardMode()), w)
                return jnp.mean(total), jax.tree.map(jnp.mean, terms)

            def vg(uu, s, w):
                (val, terms) = loss(uu, s, w)
                jac = jax.jacfwd(lambda v: loss(v, s, w)[0])(uu)
                return val, terms, jac

            self._grads[key] = jax.jit(vg)
        return self._grads[key](u, sc, w_c)
