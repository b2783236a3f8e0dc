r"""Gradient-free min-max tuning (``robust.method = "cmaes"``): CMA-ES on the worst case of an
attacked pool, with the exact chattering and the nominal cost as constraints.

The gradient min-max loop (:mod:`jaxsmc.tuner.robust`) steps along the surrogate derivative of the
tuning cost; near tuned gains that derivative does not see what sets the exact chattering (sign
flips that the smooth surrogate averages away, docs/robustness.md), so no chattering weight holds
it and the worst case stops falling where the chattering reaches its cap. This search uses exact
forward rollouts only. From the starting gains' unconstrained parameters :math:`u_0`
(:mod:`jaxsmc.tuner.reparam`), CMA-ES (the ``cma`` package) minimises

.. math::
    f(u) = w\,\frac{\max_{p \in \mathcal P} c(u, p)}{\max_{p \in \mathcal P_0} c(u_0, p)}
      + (1 - w)\,\frac{\bar J(u)}{\bar J(u_0)} + \rho\,\Big[\big(\bar\chi(u) - \chi_{max}\big)_+
      + \Big(\frac{\bar J(u)}{\bar J(u_0)} - s\Big)_+ + n_{div}(u)\Big],

* :math:`c`: ``robust.attack_cost`` (a cost of :mod:`jaxsmc.robust.costs`, or the tuning cost),
  exact controller, evaluation horizon ``eval.T``, on the pool :math:`\mathcal P` of
  ``robust.pool`` points of the disturbance set ``robust.set``;
* :math:`\bar\chi`, :math:`\bar J`, :math:`n_{div}`: the mean chattering index (paper = 1), the
  mean tuning cost and the number of diverged scenarios of the first ``scenarios.batch`` training
  scenarios at ``eval.T`` (fixed: common random numbers across candidates and generations);
* :math:`w` = ``robust.weight`` (1: the pure min-max; 0: the nominal cost alone, under the same
  constraints, a control), :math:`\chi_{max}` = ``cost.chatter_cap`` (0: no chattering
  constraint), :math:`s` = ``robust.slack`` (0: none), :math:`\rho` = ``robust.penalty``.

The pool starts as the worst points of a projected gradient attack on :math:`u_0`
(:func:`jaxsmc.robust.attack.gradient_attack`: ``robust.attack_starts`` starts x
``robust.attack_steps`` iterations); every ``robust.every`` generations an attack on CMA's mean
(new starts each time) brings its worst quarter of a pool, which replaces the pool's least costly
points at the mean (:func:`merge_pool`): the pool keeps its size, so one compiled program scores
every candidate. Every ``optim.val_every`` generations CMA's mean is validated as the gradient
loop validates (validation cost, chattering and, with ``robust.select = "attack"``, the
validation attack's worst case, :func:`jaxsmc.tuner.robust.val_worst`; order
:func:`jaxsmc.tuner.cost.better`), the starting gains included; the best is the result.
``optim.steps`` is the number of generations of ``robust.popsize`` candidates
(0: CMA's default :math:`4 + \lfloor 3 \ln n \rfloor`) from step size ``robust.sigma0`` (in units of
:math:`u`).

:func:`cmaes_minmax` checkpoints after every generation (CMA's state pickled, the pool, the best and
the history) and resumes from it.
"""

from __future__ import annotations

import dataclasses
import json
import math
import pickle
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import jax.flatten_util
import jax.numpy as jnp
import numpy as np

from ..io import write_npz
from ..robust import attack as A
from ..robust import set_toml
from ..robust import sets as Z
from . import reparam as R
from .cost import better, make_cost
from .loop import (
    HISTORY,
    TERMS,
    _write_history,
    gain_values,
    selection_limit,
    start_u,
    validate_gains,
    write_gains_history,
)
from .robust import _named_cost, _scale
from .run import Run

POOL_SEED = 4242
"""The pool attacks' seed, offset by ``scenarios.seed`` and 1000 x the generation."""

EXTRA = ["pool_worst", "sigma"]
"""The columns of this search's ``history.csv`` beside the loop's (:data:`jaxsmc.tuner.loop.HISTORY`)."""


def penalised(
    worst: float,
    worst0: float,
    terms: dict,
    total0: float,
    cap: float,
    slack: float,
    rho: float,
    weight: float = 1.0,
) -> float:
    """:math:`f(u)` of the module docstring from the pool's worst cost ``worst`` (``worst0`` at the
    start), the training ``terms`` (``total``, ``chatter``, ``failures``; ``total0`` at the start),
    the chattering cap ``cap`` and the cost factor ``slack`` (0: off), the penalty ``rho`` and the
    pool's weight ``weight``; a non-finite value is ``1e30`` (CMA ranks it last)."""
    viol = terms["failures"]
    if cap:
        viol += max(0.0, terms["chatter"] - cap)
    if slack:
        viol += max(0.0, terms["total"] / total0 - slack)
    f = weight * worst / worst0 + (1.0 - weight) * terms["total"] / total0 + rho * viol
    return f if math.isfinite(f) else 1e30


def merge_pool(pool: Z.Point, costs, new: Z.Point) -> Z.Point:
    """The pool after a refresh: the ``new`` points, then the ``pool.n - new.n`` points of ``pool``
    of the highest ``costs`` (at the current gains; a non-finite cost ranks first)."""
    c = np.asarray(costs, np.float64)
    keep = np.argsort(-np.where(np.isfinite(c), c, np.inf), kind="stable")[: pool.n - new.n]
    return jax.tree.map(
        lambda a, b: np.concatenate([np.asarray(a), np.asarray(b)[..., keep]], axis=-1), new, pool
    )


class _Problem:
    """The compiled pieces of one search: the pool's scorer, the refresh attack and the training
    terms."""

    def __init__(self, run: Run):
        tc, r = run.tc, run.tc.robust
        self.run, self.T = run, tc.eval.T
        self.cfg = run.cfg(self.T)
        dset = set_toml.load_set(r.set or None)
        norm = run.norm("val", tc.scenarios.val, self.T)
        cost, scale = _named_cost(run, make_cost(tc, norm)), _scale(norm, self.T)
        self.size = run.pad(r.pool)
        self.add = min(self.size, run.pad(max(1, self.size // 4)))
        self.score = A.Context(self.cfg, dset, cost, scale, run.devices, self.size)
        self.attacker = A.Context(self.cfg, dset, cost, scale, run.devices, run.pad(r.attack_starts))
        self.batch = run.pad(tc.scenarios.batch)

    def _at(self, ctx: A.Context, u) -> A.Context:
        ctx.cfg = R.apply(self.cfg, self.run.params, u)
        return ctx

    def pool_costs(self, u, pool: Z.Point) -> np.ndarray:
        return self._at(self.score, u).forward(pool)

    def attack(self, u, generation: int, n: int) -> Z.Point:
        """The ``n`` worst points that an attack on ``u`` finds (starts of its own per generation)."""
        ctx = self._at(self.attacker, u)
        seed = POOL_SEED + self.run.tc.scenarios.seed + 1000 * generation
        worst, _ = A.gradient_attack(ctx, self.run.tc.robust.attack_steps * ctx.starts, seed=seed, keep=n)
        assert worst.points is not None  # an attack keeps its worst points
        return worst.points  # n of them: the config holds pool <= attack_starts x attack_steps

    def train_terms(self, u) -> dict:
        return self.run.cost_of(u, "train", self.batch, self.T)


def cmaes_minmax(
    run: Run, out: Path, resume: bool = False, progress: Callable | None = None, u_start: dict | None = None
) -> dict:
    """CMA-ES min-max from the starting gains for ``optim.steps`` generations; writes
    ``checkpoint.npz``, ``history.csv`` and ``gains_history.npz`` in ``out`` and returns what
    :func:`jaxsmc.tuner.loop.train` returns (``u``, ``step``, ``val``, ``final_u``, ``history``).
    The start is ``run.u0`` (the base config's gains, e.g. a ``base.gains`` file of nominal-tuned
    gains), or ``u_start`` as in :func:`jaxsmc.tuner.loop.train` (a parameter it lacks starts at
    ``run.u0``'s value; one the run does not tune is refused)."""
    import cma

    tc, r = run.tc, run.tc.robust
    o = tc.optim
    u0 = start_u(run, u_start)
    prob = _Problem(run)
    flat0, unravel = jax.flatten_util.ravel_pytree(u0)
    to_u = lambda x: unravel(jnp.asarray(x, flat0.dtype))  # noqa: E731
    ck = Path(out) / "checkpoint.npz"
    if resume and ck.exists():
        st = _restore(ck)
        run.log(f"resuming at generation {st['generation']} from {ck}")
    else:
        lam = r.popsize or 4 + int(3 * math.log(flat0.size))
        es = cma.CMAEvolutionStrategy(
            np.asarray(flat0, np.float64),
            r.sigma0,
            {"popsize": lam, "seed": tc.scenarios.seed + 1, "verbose": -9},
        )
        pool = prob.attack(u0, 0, prob.size)
        t = prob.train_terms(u0)
        v0 = validate_gains(run, u0)
        st = {
            "generation": 0,
            "es": es,
            "pool": pool,
            "worst0": float(np.max(prob.pool_costs(u0, pool))),
            "total0": t["total"],
            "v0": v0,
            "best": {"step": 0, "val": v0, "u": np.asarray(flat0).tolist()},
            "history": [],
            "gains_history": [],
        }
    es, pool = st["es"], st["pool"]
    limit = selection_limit(tc, st["v0"])
    cap = tc.cost.chatter_cap
    t0 = time.perf_counter() - (st["history"][-1]["wall_s"] if st["history"] else 0.0)
    for g in range(st["generation"] + 1, o.steps + 1):
        if g > 1 and (g - 1) % r.every == 0:  # the last generation's mean attacked
            done = to_u(es.mean)
            pool = merge_pool(pool, prob.pool_costs(done, pool), prob.attack(done, g - 1, prob.add))
        X = es.ask()
        scored = []
        for x in X:
            u = to_u(x)
            w = prob.pool_costs(u, pool)
            worst = float(np.max(w)) if np.all(np.isfinite(w)) else math.inf
            terms = prob.train_terms(u)
            f = penalised(worst, st["worst0"], terms, st["total0"], cap, r.slack, r.penalty, r.weight)
            scored.append((f, worst, terms))
        es.tell(X, [s[0] for s in scored])
        f, worst, terms = min(scored, key=lambda s: s[0])
        mean = to_u(es.mean)
        row: dict[str, Any] = {k: None for k in HISTORY + EXTRA}
        row.update(
            step=g,
            horizon=prob.T,
            loss=f,
            **{k: terms[k] for k in TERMS},
            grad_norm=None,
            skipped=0,
            lr_scale=1.0,
            w_chatter=r.penalty,
            rolled_back=0,
            pool_worst=worst,
            sigma=float(es.sigma),
        )
        if g % o.val_every == 0 or g == o.steps:
            v = validate_gains(run, mean)
            row.update(
                val_total=v["total"],
                val_tracking=v["tracking"],
                val_chatter=v["chatter"],
                val_failures=v["failures"],
                val_worst=v.get("worst"),
            )
            if better(v, st["best"]["val"], cap, limit):
                st["best"] = {"step": g, "val": v, "u": np.asarray(es.mean).tolist()}
        row["wall_s"] = time.perf_counter() - t0
        st.update(
            generation=g,
            pool=pool,
            history=[*st["history"], row],
            gains_history=[
                *st["gains_history"],
                {k: a.tolist() for k, a in gain_values(mean, run.params).items()},
            ],
        )
        _save(ck, st)
        if progress is not None:
            progress(row, o.steps)
    _write_history(Path(out) / "history.csv", st["history"], HISTORY + EXTRA)
    write_gains_history(Path(out) / "gains_history.npz", st["gains_history"])
    return {
        "u": to_u(np.asarray(st["best"]["u"])),
        "step": st["best"]["step"],
        "val": st["best"]["val"],
        "final_u": to_u(es.mean),
        "history": st["history"],
    }


def _save(path: Path, st: dict):
    """The search's state: CMA's pickled, the pool's arrays, the rest as JSON."""
    write_npz(
        path,
        es=np.frombuffer(pickle.dumps(st["es"]), np.uint8),
        **{f"pool.{f.name}": np.asarray(getattr(st["pool"], f.name)) for f in dataclasses.fields(st["pool"])},
        state=np.asarray(json.dumps({k: v for k, v in st.items() if k not in ("es", "pool")})),
    )


def _restore(path: Path) -> dict:
    z = np.load(path, allow_pickle=False)
    st = json.loads(str(z["state"]))
    st["es"] = pickle.loads(z["es"].tobytes())  # the run's own file (written by _save)
    st["pool"] = Z.Point(**{k[5:]: z[k] for k in z.files if k.startswith("pool.")})
    return st
