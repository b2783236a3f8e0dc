"""The tuning loop: the optimiser (:func:`make_optimizer`), the state carried from step to step
(:class:`TrainState`), one optimiser step as a pure function (:func:`train_step`), what a
validation does to the state (:func:`after_validation`), and :func:`train`, which drives them with
validation, rollback, checkpoints and resume.

Optimiser: optax chain of global-norm clipping and Adam on a warm-up + cosine schedule, wrapped in
``apply_if_finite`` (a step whose gradient is not finite is skipped and counted), then the
step-size factor that every rollback halves (``optax.inject_hyperparams(optax.scale)``, its
``step_size`` a hyperparameter in the optimiser's state). Minibatches come
from the ``train`` split (reused ``reuse`` steps), a horizon curriculum lengthens rollouts, the
exact controller is validated on the ``val`` split every ``val_every`` steps, and the best gains on
validation are kept.
"""

from __future__ import annotations

import csv
import io
import json
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from ..io import atomic_write, write_npz
from . import reparam as R
from .config import TuneConfig, TuningError
from .cost import better, dual_step
from .robust import val_worst
from .run import Run

TERMS = ("tracking", "position", "attitude", "chatter", "effort", "adapt", "safety")
HISTORY = [
    "step",
    "horizon",
    "loss",
    *TERMS,
    "grad_norm",
    "skipped",
    "lr_scale",
    "w_chatter",
    "val_total",
    "val_tracking",
    "val_chatter",
    "val_failures",
    "val_worst",
    "rolled_back",
    "wall_s",
]


def make_optimizer(tc: TuneConfig):
    o = tc.optim
    warm = max(1, o.warmup)
    sched = optax.warmup_cosine_decay_schedule(0.0, o.lr, warm, max(o.steps, warm + 1), end_value=0.1 * o.lr)
    inner = optax.chain(optax.clip_by_global_norm(o.clip), optax.adam(sched))
    return optax.chain(
        optax.apply_if_finite(inner, max_consecutive_errors=o.steps + 1),
        optax.inject_hyperparams(optax.scale, hyperparam_dtype=np.float32)(step_size=1.0),
    )


def lr_scale(opt_state) -> float:
    """The step-size factor of the optimiser state of :func:`make_optimizer` (1, halved by every
    rollback)."""
    return float(opt_state[1].hyperparams["step_size"])


def with_lr_scale(opt_state, factor: float):
    """``opt_state`` with the step-size factor ``factor`` (float32: a power of two stays exact)."""
    scale = opt_state[1]
    hyper = {**scale.hyperparams, "step_size": jnp.asarray(factor, np.float32)}
    return (opt_state[0], scale._replace(hyperparams=hyper))


def skipped(opt_state) -> int:
    """The steps ``apply_if_finite`` skipped so far (non-finite gradients)."""
    return int(opt_state[0].total_notfinite)


class TrainState(NamedTuple):
    """What the loop carries from one step to the next, arrays only; the records of the run
    (:class:`Log`) are kept beside it, and a checkpoint holds both."""

    step: np.ndarray  # () int: optimiser steps done
    u: dict  # the unconstrained parameters (:mod:`jaxsmc.tuner.reparam`)
    opt_state: optax.OptState  # the optimiser's state, the step-size factor in it (lr_scale)
    w_chatter: np.ndarray  # () float64: the chattering weight (the constraint's multiplier)
    best_step: np.ndarray  # () int: the step of the best gains on validation (-1: none yet)
    best_u: dict  # those gains' unconstrained parameters
    best_val: dict  # their validation (:meth:`Run.cost_of`), each value a () float64 array


class Log(NamedTuple):
    """The records of a run, beside its :class:`TrainState`: one row of ``HISTORY`` a step and
    the gains after every step (``{name: list}``)."""

    history: list
    gains_history: list


class Gradient(NamedTuple):
    """The training loss of one step's minibatch at the state's gains: its horizon, the mean
    loss, its mean terms and its gradient in ``u``."""

    horizon: float
    loss: jax.Array
    terms: dict
    grad: dict


def init_state(opt, u0: dict, w_chatter: float) -> TrainState:
    """The state before the first step: no best gains yet (``best_step`` -1)."""
    return TrainState(
        step=np.asarray(0),
        u=u0,
        opt_state=opt.init(u0),
        w_chatter=np.asarray(w_chatter, np.float64),
        best_step=np.asarray(-1),
        best_u=u0,
        best_val={},
    )


def with_best(state: TrainState, v: dict) -> TrainState:
    """``state`` with its gains, validated as ``v``, the best so far."""
    val = {k: np.asarray(x, np.float64) for k, x in v.items() if x is not None}
    return state._replace(best_step=np.asarray(state.step), best_u=state.u, best_val=val)


def best_val(state: TrainState) -> dict:
    """The best gains' validation as Python numbers (``failures`` an int)."""
    return {k: int(a) if k == "failures" else float(a) for k, a in state.best_val.items()}


def train_step(state: TrainState, batch: Gradient, opt) -> tuple[TrainState, dict]:
    """One optimiser step of ``opt`` from ``state`` along ``batch.grad`` (the step-size factor is
    the optimiser's last stage); returns the new state and the step's history row (validation
    columns empty). Pure: nothing is written or logged."""
    gnorm = float(optax.tree.norm(batch.grad))
    updates, opt_state = opt.update(batch.grad, state.opt_state, state.u)
    u = optax.apply_updates(state.u, updates)
    row = {
        "step": int(state.step) + 1,
        "horizon": batch.horizon,
        "loss": float(batch.loss),
        **{k: float(batch.terms[k]) for k in TERMS},
        "grad_norm": gnorm,
        "skipped": skipped(opt_state),
        "lr_scale": lr_scale(state.opt_state),
        "w_chatter": float(state.w_chatter),
        "val_total": None,
        "val_tracking": None,
        "val_chatter": None,
        "val_failures": None,
        "val_worst": None,
        "rolled_back": 0,
    }
    return state._replace(step=np.asarray(state.step + 1), u=u, opt_state=opt_state), row


def after_validation(
    state: TrainState, v: dict, row: dict, tc: TuneConfig, limit: float | None = None
) -> tuple[TrainState, dict]:
    """The state and row after the validation ``v`` (:meth:`Run.cost_of`, with ``worst`` under
    ``robust.select = "attack"``) of ``state.u``: the chattering multiplier takes its
    :func:`dual_step`; gains better than the best (:func:`better`, with the validation cost
    ``limit`` of the robust selection) become the best; otherwise, with ``optim.rollback``, more
    diverged scenarios than the best or a cost above ``rollback`` times the best's restore the
    best gains, zero Adam's moments and halve the step size. Pure."""
    o = tc.optim
    row = {
        **row,
        "val_total": v["total"],
        "val_tracking": v["tracking"],
        "val_chatter": v["chatter"],
        "val_failures": v["failures"],
        "val_worst": v.get("worst"),
    }
    state = state._replace(w_chatter=np.asarray(dual_step(float(state.w_chatter), v["chatter"], tc)))
    assert state.best_step >= 0  # set by the first validation, before any step
    best = best_val(state)
    if better(v, best, tc.cost.chatter_cap, limit):
        return with_best(state, v), row
    if o.rollback and (v["failures"] > best["failures"] or v["total"] > o.rollback * best["total"]):
        state = state._replace(
            u=state.best_u,
            opt_state=with_lr_scale(reset_moments(state.opt_state), 0.5 * lr_scale(state.opt_state)),
        )
        row["rolled_back"] = 1
    return state, row


def reset_moments(state):
    """Adam's first and second moments set to zero (its step count, hence the schedule, kept)."""

    def reset(x):
        if isinstance(x, optax.ScaleByAdamState):
            return x._replace(mu=jax.tree.map(jnp.zeros_like, x.mu), nu=jax.tree.map(jnp.zeros_like, x.nu))
        return x

    return jax.tree.map(reset, state, is_leaf=lambda x: isinstance(x, optax.ScaleByAdamState))


def gain_values(u: dict, params) -> dict:
    """The gains of ``u`` as numpy arrays, by name."""
    return {k: np.asarray(v) for k, v in R.values(u, params).items()}


def start_u(run: Run, u_start: dict | None) -> dict:
    """The parameters a run starts from: ``run.u0``, with the values of ``u_start`` where it has
    them (cast to ``run.u0``'s dtypes); a parameter of ``u_start`` the run does not tune is
    refused (ValueError), since its value would be lost."""
    extra = sorted(set(u_start or {}) - set(run.u0))
    if extra:
        raise ValueError(f"u_start: {', '.join(extra)} not among this run's tune.params")
    start = u_start or {}
    return {k: jnp.asarray(start.get(k, a), a.dtype) for k, a in run.u0.items()}


def validate_gains(run: Run, u: dict) -> dict:
    """The exact-controller validation of ``u`` (:meth:`Run.cost_of` on the ``val`` split at the
    evaluation horizon), with ``worst`` (:func:`val_worst`) under ``robust.select = "attack"``."""
    tc = run.tc
    v = run.cost_of(u, "val", tc.scenarios.val, tc.eval.T)
    return {**v, "worst": val_worst(run, u)} if tc.robust.select == "attack" else v


def selection_limit(tc: TuneConfig, v0: dict) -> float | None:
    """The validation cost limit of the robust selection (``robust.slack`` times the starting
    gains' validation ``v0``; inf without slack), or None under the nominal selection."""
    if tc.robust.select != "attack":
        return None
    slack = tc.robust.slack
    return slack * v0["total"] if slack else math.inf


def train(
    run: Run, out: Path, resume: bool = False, progress: Callable | None = None, u_start: dict | None = None
) -> dict:
    """Run (or continue) the gradient-based tuning; returns the state of the best-on-validation
    gains. Writes ``history.csv``, ``checkpoint.npz`` and ``gains_history.npz`` in ``out``.
    ``u_start``: the parameters the optimiser starts from (default ``run.u0``, the base config's
    gains; the costs stay normalised by the base gains either way), to continue from tuned gains;
    a tuned parameter it does not hold starts at the base config's value.

    The starting gains are validated first and every ``val_every`` steps the tuned ones (exact
    controller); the best gains, the starting ones included (so the result is never worse on
    validation than the start), are those with the fewest diverged validation scenarios, then
    (with ``cost.chatter_cap``) the least chattering above the cap, then the lowest cost (with
    ``robust.select = "attack"``: then the least cost above ``robust.slack`` times the starting
    gains', then the lowest worst case of the validation attack, :func:`val_worst`). A
    validation with more diverged scenarios than the best, or a cost above ``optim.rollback``
    times the best, rolls the gains back to the best, zeroes Adam's moments and halves the step
    size from then on (short training rollouts cannot see every failure that a long validation
    rollout shows)."""
    tc, params = run.tc, run.params
    o = tc.optim
    opt = make_optimizer(tc)
    u0 = start_u(run, u_start)
    state, log = init_state(opt, u0, tc.cost.w_chatter), Log([], [])
    ck = out / "checkpoint.npz"
    if resume and ck.exists():
        state, log = _restore(ck, state)
        run.log(f"resuming at step {int(state.step)} from {ck}")
    t0 = time.perf_counter() - (log.history[-1]["wall_s"] if log.history else 0.0)
    on_attack = tc.robust.select == "attack"
    limit = None
    if state.best_step < 0 or on_attack:  # the starting gains are the first candidate
        run.log(
            f"validating the starting gains on {tc.scenarios.val} scenarios of {tc.eval.T:g} s "
            "(compiling the evaluator first: cached next time)"
        )
        v0 = validate_gains(run, u0)
        if state.best_step < 0:
            state = with_best(state, v0)
        limit = selection_limit(tc, v0)
    horizon = None
    while (step := int(state.step)) < o.steps:
        if run.horizon(step) != horizon:
            run.log(
                f"step {step + 1}: compiling the gradient at horizon {run.horizon(step):g} s "
                "(once per horizon; cached next time)"
            )
        horizon = run.horizon(step)
        loss, terms, g = run.value_and_grad(state.u, step, float(state.w_chatter))
        state, row = train_step(state, Gradient(horizon, loss, terms, g), opt)
        step += 1
        if step % o.val_every == 0 or step == o.steps:
            v = validate_gains(run, state.u)
            state, row = after_validation(state, v, row, tc, limit)
            if row["rolled_back"]:
                run.log(
                    f"step {step}: validation {v['total']:.4g} with {v['failures']} diverged "
                    f"(best {best_val(state)['total']:.4g} at step {int(state.best_step)}): rolled "
                    f"back to the best gains, step size x{lr_scale(state.opt_state):g}"
                )
        row["wall_s"] = time.perf_counter() - t0
        log.history.append(row)
        log.gains_history.append({k: a.tolist() for k, a in gain_values(state.u, params).items()})
        if step % o.checkpoint_every == 0 or step == o.steps:
            _save(out, state, log)
        if progress is not None:
            progress(row, o.steps)
        if step >= 10 and row["skipped"] > o.max_skip_share * step:
            _save(out, state, log)
            raise TuningError(
                f"stopped at step {step}: {row['skipped']} of {step} steps had a "
                f"non-finite gradient (more than optim.max_skip_share = "
                f"{o.max_skip_share}); try a smaller optim.lr or the 'smooth' surrogate"
            )
    _write_history(out / "history.csv", log.history)
    write_gains_history(out / "gains_history.npz", log.gains_history)
    return {
        "u": state.best_u,
        "step": int(state.best_step),
        "val": best_val(state),
        "final_u": state.u,
        "history": log.history,
    }


def write_gains_history(path: Path, gh: list):
    """``gains_history.npz``: per gain, its values after every step (rows of ``gh``)."""
    write_npz(path, **{k: np.asarray([h[k] for h in gh]) for k in gh[0]} if gh else {})


def _save(out: Path, state: TrainState, log: Log):
    """``checkpoint.npz`` (the state's arrays by name, the optimiser's leaves in tree order, the
    log as JSON) and ``history.csv``."""
    arrays = {
        "step": state.step,
        "w_chatter": state.w_chatter,
        "best_step": state.best_step,
        **{f"u.{k}": np.asarray(v) for k, v in state.u.items()},
        **{f"best_u.{k}": np.asarray(v) for k, v in state.best_u.items()},
        **{f"best_val.{k}": v for k, v in state.best_val.items()},
        **{f"opt.{i}": np.asarray(a) for i, a in enumerate(jax.tree.leaves(state.opt_state))},
        "history": np.asarray(json.dumps(log.history)),
        "gains_history": np.asarray(json.dumps(log.gains_history)),
    }
    write_npz(out / "checkpoint.npz", **arrays)
    _write_history(out / "history.csv", log.history)


def _restore(path: Path, template: TrainState) -> tuple[TrainState, Log]:
    """The state and log of a checkpoint; ``template`` (a fresh state) gives the optimiser state's
    structure and the dtypes."""
    z = np.load(path, allow_pickle=False)
    leaves, treedef = jax.tree.flatten(template.opt_state)
    opt_state = jax.tree.unflatten(
        treedef, [jnp.asarray(z[f"opt.{i}"]).astype(leaf.dtype) for i, leaf in enumerate(leaves)]
    )
    group = lambda name: {k.split(".", 1)[1]: z[k] for k in z.files if k.startswith(name + ".")}  # noqa: E731
    state = TrainState(
        step=z["step"],
        u={k: jnp.asarray(z[f"u.{k}"], a.dtype) for k, a in template.u.items()},
        opt_state=opt_state,
        w_chatter=z["w_chatter"],
        best_step=z["best_step"],
        best_u={k: jnp.asarray(z[f"best_u.{k}"], a.dtype) for k, a in template.u.items()},
        best_val=group("best_val"),
    )
    return state, Log(json.loads(str(z["history"])), json.loads(str(z["gains_history"])))


def _write_history(path, history, fields=HISTORY):
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=fields, lineterminator="\n")
    w.writeheader()
    for r in history:
        w.writerow({k: ("" if r.get(k) is None else r[k]) for k in fields})
    atomic_write(path, buf.getvalue())
