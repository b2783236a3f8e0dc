r"""Gradient-free baselines of a tuning run, from the ecosystem, on the same bounded
reparameterisation (:mod:`jaxsmc.tuner.reparam`) and the same cost (exact controller):

* ``cmaes``: CMA-ES (the ``cma`` package, Hansen's reference implementation) on the flattened
  unconstrained parameters :math:`u`, started at the starting gains' :math:`u_0` with step size
  :math:`\sigma_0` (``baseline.sigma0``, in units of :math:`u`: at the centre of a log-bounded
  gain's range, :math:`\Delta u = 1` is a factor :math:`(hi/lo)^{1/4}`) and population
  :math:`\lambda` (``baseline.popsize``, 0: CMA's default :math:`4 + \lfloor 3\ln n\rfloor`); the
  candidates of a generation are scored on the same minibatch (common random numbers);
* ``tpe``: Bayesian optimisation with optuna's tree-structured Parzen estimator (the optional extra
  ``jaxsmc[bayes]``), each gain suggested inside its bounds (log-uniform for a positive gain,
  uniform for an exponent: the reparameterisation's own scales), one minibatch per trial.

Both score candidates on ``baseline.batch`` training scenarios at the final training horizon, stop
at ``budget`` scenario-rollouts (the gradient run's count) or after ``seconds`` of wall clock,
validate their incumbent (CMA's mean, TPE's best trial) on the ``val`` split every quarter of the
budget and return the best on validation, with a history of (rollouts, seconds, validation cost).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import jax
import jax.flatten_util
import jax.numpy as jnp
import numpy as np

from .._schema import ConfigError
from ..batch import evaluate as E
from . import reparam as R
from .config import Baseline
from .cost import better, make_cost
from .run import Run

METHODS = ("cmaes", "tpe")
LABELS = {"cmaes": "CMA-ES baseline", "tpe": "TPE baseline"}


def _train_cost(run: Run, u, T, start, batch) -> float:
    """Mean exact-controller training cost of ``u`` on ``batch`` scenarios from ``start``."""
    sc = run.scenarios("train", batch, start=start)
    cfg = run.cfg(T, train=True)
    fn = run.cache.get(("baseline-eval", T, batch), lambda: E.make_evaluator(cfg, sc, run.devices))
    m = fn(R.apply(cfg, run.params, u), sc)
    total, _ = make_cost(run.tc, run.norm("train", batch, T, train=True), train=True)(
        jax.tree.map(jnp.asarray, m)
    )
    return float(jnp.mean(total))


class _Tracker:
    """Best-on-validation bookkeeping shared by the baselines."""

    def __init__(self, run: Run, budget: int, seconds: float | None):
        self.run, self.budget, self.seconds = run, budget, seconds
        tc = run.tc
        self.n_val, self.T_eval = tc.scenarios.val, tc.eval.T
        self.cap = tc.cost.chatter_cap
        self.t0 = time.perf_counter()
        self.rollouts = 0
        v = run.cost_of(run.u0, "val", self.n_val, self.T_eval)
        self.best: dict[str, Any] = {"rollouts": 0, "val": v, "u": run.u0}
        self.history = [{"rollouts": 0, "seconds": 0.0, "val_total": v["total"]}]
        self.next_check = budget // 4
        self.next_time = None if seconds is None else seconds / 4

    def elapsed(self) -> float:
        return time.perf_counter() - self.t0

    def spent(self, next_cost: int = 0) -> bool:
        """The budget is spent, or would be by ``next_cost`` more rollouts, or the time is up."""
        over_time = self.seconds is not None and self.elapsed() >= self.seconds
        return self.rollouts + next_cost > self.budget or over_time

    def maybe_validate(self, u_of: Callable, force: bool = False):
        due = self.rollouts >= self.next_check or (
            self.next_time is not None and self.elapsed() >= self.next_time
        )
        if not (force or due):
            return
        self.next_check = self.rollouts + max(1, self.budget // 4)
        if self.seconds is not None:
            self.next_time = self.elapsed() + self.seconds / 4
        u = u_of()
        v = self.run.cost_of(u, "val", self.n_val, self.T_eval)
        if better(v, self.best["val"], self.cap):
            self.best = {"rollouts": self.rollouts, "val": v, "u": u}
        self.history.append(
            {"rollouts": self.rollouts, "seconds": time.perf_counter() - self.t0, "val_total": v["total"]}
        )


def cmaes_baseline(
    run: Run,
    budget: int,
    seconds: float | None = None,
    progress: Callable | None = None,
    settings: Baseline | None = None,
) -> dict:
    """CMA-ES (module docstring) for ``budget`` rollouts or ``seconds``; returns ``u`` (best on
    validation), ``label``, ``iters`` (generations), ``rollouts``, ``val`` and ``history``;
    ``settings`` as :func:`run_baseline`'s."""
    import cma

    b = run.tc.baseline if settings is None else settings
    batch = run.pad(b.batch or run.tc.scenarios.batch)
    flat0, unravel = jax.flatten_util.ravel_pytree(run.u0)
    x0 = np.asarray(flat0, np.float64)
    lam = b.popsize or 4 + int(3 * math.log(x0.size))
    es = cma.CMAEvolutionStrategy(
        x0, b.sigma0, {"popsize": lam, "seed": run.tc.scenarios.seed + 1, "verbose": -9}
    )
    T = run.horizon(run.tc.optim.steps - 1)
    to_u = lambda x: unravel(jnp.asarray(x, flat0.dtype))  # noqa: E731
    _check_budget(budget, lam * batch, f"one generation ({lam} candidates x {batch} scenarios)")
    track = _Tracker(run, budget, seconds)
    gen = 0
    while not track.spent(lam * batch):
        X = es.ask()
        start = gen * batch
        f = [_train_cost(run, to_u(x), T, start, batch) for x in X]
        f = [v if math.isfinite(v) else 1e30 for v in f]
        es.tell(X, f)
        gen += 1
        track.rollouts += lam * batch
        track.maybe_validate(lambda: to_u(es.mean))
        if progress is not None:
            progress(track.rollouts, budget)
    track.maybe_validate(lambda: to_u(es.mean), force=track.history[-1]["rollouts"] != track.rollouts)
    return _result(track, "cmaes", gen, {"popsize": lam, "sigma0": b.sigma0, "batch": batch})


def tpe_baseline(
    run: Run,
    budget: int,
    seconds: float | None = None,
    progress: Callable | None = None,
    settings: Baseline | None = None,
) -> dict:
    """optuna's TPE (module docstring) for ``budget`` rollouts or ``seconds``."""
    try:
        import optuna
    except ImportError:
        raise ConfigError(
            "baseline.method = 'tpe' needs optuna: pip install 'jaxsmc[bayes]' (or pip install optuna)"
        ) from None
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    b = run.tc.baseline if settings is None else settings
    batch = run.pad(b.batch or run.tc.scenarios.batch)
    T = run.horizon(run.tc.optim.steps - 1)
    start_vals = {k: np.asarray(v) for k, v in R.values(run.u0, run.params).items()}
    sampler = optuna.samplers.TPESampler(seed=run.tc.scenarios.seed + 1)
    study = optuna.create_study(direction="minimize", sampler=sampler)
    study.enqueue_trial(
        {f"{p.name}[{i}]": float(v) for p in run.params for i, v in enumerate(np.ravel(start_vals[p.name]))}
    )
    dtype = run.u0[run.params[0].name].dtype

    def u_of(params: dict) -> dict:
        out = {}
        for p in run.params:
            shape = np.shape(start_vals[p.name])
            v = np.asarray([params[f"{p.name}[{i}]"] for i in range(int(np.prod(shape) or 1))]).reshape(shape)
            v = np.clip(v, p.lo + 1e-9 * (p.hi - p.lo), p.hi - 1e-9 * (p.hi - p.lo))
            out[p.name] = jnp.asarray(R.to_u(v, p), dtype)
        return out

    _check_budget(budget, batch, f"one trial ({batch} scenarios)")
    track = _Tracker(run, budget, seconds)
    trial_no = 0
    while not track.spent(batch):
        trial = study.ask()
        params = {}
        for p in run.params:
            for i in range(int(np.size(start_vals[p.name]))):
                params[f"{p.name}[{i}]"] = trial.suggest_float(
                    f"{p.name}[{i}]", p.lo, p.hi, log=p.kind == "log"
                )
        v = _train_cost(run, u_of(params), T, trial_no * batch, batch)
        study.tell(trial, v if math.isfinite(v) else 1e30)
        trial_no += 1
        track.rollouts += batch
        track.maybe_validate(lambda: u_of(study.best_params))
        if progress is not None:
            progress(track.rollouts, budget)
    track.maybe_validate(
        lambda: u_of(study.best_params), force=track.history[-1]["rollouts"] != track.rollouts
    )
    return _result(track, "tpe", trial_no, {"batch": batch})


def _check_budget(budget: int, need: int, what: str):
    if budget < need:
        raise ConfigError(f"baseline budget of {budget} rollouts is smaller than {what}")


def _result(track: _Tracker, method: str, iters: int, setup: dict) -> dict:
    return {
        "u": track.best["u"],
        "label": LABELS[method],
        "method": method,
        "iters": iters,
        "rollouts": track.rollouts,
        "seconds": time.perf_counter() - track.t0,
        "val": track.best["val"],
        "history": track.history,
        "setup": setup,
    }


def run_baseline(
    run: Run,
    budget: int,
    seconds: float | None = None,
    progress: Callable | None = None,
    settings: Baseline | None = None,
) -> dict:
    """The baseline that ``baseline.method`` names (:data:`METHODS`), with ``budget`` rollouts
    (and at most ``seconds`` of wall clock, if given); ``settings``: the ``[baseline]`` section
    to use instead of the run's (a comparison varies it on one compiled run)."""
    method = (run.tc.baseline if settings is None else settings).method
    if method not in METHODS:
        raise ConfigError(f"baseline.method: expected one of {', '.join(METHODS)}, got {method!r}")
    fn = cmaes_baseline if method == "cmaes" else tpe_baseline
    return fn(run, budget, seconds, progress, settings)
