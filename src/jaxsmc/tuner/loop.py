"""The tuning loop: the optimiser (:func:`make_optimizer`), the state carried from step to step
(:class:`TrainState`), one optimiser step as a pure function (:func:`train_step`), what a
validation does to the state (:func:`after_validation`), and :func:`train`, which drives them with
validation, rollback, checkpoints and resume.

Optimiser: optax chain of global-norm clipping and Adam on a warm-up + cosine schedule, wrapped in
``apply_if_finite`` (a step whose gradient is not finite is skipped and counted). Minibatches come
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
from .config import TuningError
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


def make_optimizer(tc: dict):
    o = tc["optim"]
    warm = max(1, o["warmup"])
    sched = optax.warmup_cosine_decay_schedule(
        0.0, o["lr"], warm, max(o["steps"], warm + 1), end_value=0.1 * o["lr"]
    )
    inner = optax.chain(optax.clip_by_global_norm(o["clip"]), optax.adam(sched))
    return optax.apply_if_finite(inner, max_consecutive_errors=o["steps"] + 1)


class TrainState(NamedTuple):
    """Everything the loop carries from one step to the next; a checkpoint holds all of it."""

    step: int  # optimiser steps done
    u: dict  # the unconstrained parameters (:mod:`jaxsmc.tuner.reparam`)
    opt_state: optax.OptState  # the optimiser's state
    best: dict | None  # best on validation so far: {"step", "val", "u" (nested lists)}
    lr_scale: float  # step-size factor, halved by every rollback
    w_chatter: float  # the chattering weight (the constraint's multiplier, dual_step)
    history: list  # one row of HISTORY a step
    gains_history: list  # the gains after every step, {name: list}


class Gradient(NamedTuple):
    """The training loss of one step's minibatch at the state's gains: its horizon, the mean
    loss, its mean terms and its gradient in ``u``."""

    horizon: float
    loss: jax.Array
    terms: dict
    grad: dict


def init_state(opt, u0: dict, w_chatter: float) -> TrainState:
    return TrainState(
        step=0,
        u=u0,
        opt_state=opt.init(u0),
        best=None,
        lr_scale=1.0,
        w_chatter=w_chatter,
        history=[],
        gains_history=[],
    )


def train_step(state: TrainState, batch: Gradient, opt) -> tuple[TrainState, dict]:
    """One optimiser step of ``opt`` from ``state`` along ``batch.grad``, scaled by
    ``state.lr_scale``; returns the new state and the step's history row (validation columns
    empty). Pure: nothing is written or logged."""
    gnorm = float(optax.tree.norm(batch.grad))
    updates, opt_state = opt.update(batch.grad, state.opt_state, state.u)
    u = optax.apply_updates(state.u, jax.tree.map(lambda a: state.lr_scale * a, updates))
    row = {
        "step": state.step + 1,
        "horizon": batch.horizon,
        "loss": float(batch.loss),
        **{k: float(batch.terms[k]) for k in TERMS},
        "grad_norm": gnorm,
        "skipped": int(opt_state.total_notfinite),
        "lr_scale": state.lr_scale,
        "w_chatter": state.w_chatter,
        "val_total": None,
        "val_tracking": None,
        "val_chatter": None,
        "val_failures": None,
        "val_worst": None,
        "rolled_back": 0,
    }
    return state._replace(step=state.step + 1, u=u, opt_state=opt_state), row


def after_validation(
    state: TrainState, v: dict, row: dict, tc: dict, dtypes: dict, limit: float | None = None
) -> tuple[TrainState, dict]:
    """The state and row after the validation ``v`` (:meth:`Run.cost_of`, with ``worst`` under
    ``robust.select = "attack"``) of ``state.u``: the chattering multiplier takes its
    :func:`dual_step`; gains better than the best (:func:`better`, with the validation cost
    ``limit`` of the robust selection) become the best; otherwise, with ``optim.rollback``, more
    diverged scenarios than the best or a cost above ``rollback`` times the best's restore the
    best gains (cast to ``dtypes``), zero Adam's moments and halve the step size. Pure."""
    o = tc["optim"]
    row = {
        **row,
        "val_total": v["total"],
        "val_tracking": v["tracking"],
        "val_chatter": v["chatter"],
        "val_failures": v["failures"],
        "val_worst": v.get("worst"),
    }
    state = state._replace(w_chatter=dual_step(state.w_chatter, v["chatter"], tc))
    best = state.best
    assert best is not None  # set by the first validation, before any step
    if better(v, best["val"], tc["cost"]["chatter_cap"], limit):
        return state._replace(best={"step": state.step, "val": v, "u": _lists(state.u)}), row
    if o["rollback"] and (
        v["failures"] > best["val"]["failures"] or v["total"] > o["rollback"] * best["val"]["total"]
    ):
        state = state._replace(
            u=_arrays(best["u"], dtypes),
            opt_state=reset_moments(state.opt_state),
            lr_scale=state.lr_scale * 0.5,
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
    v = run.cost_of(u, "val", tc["scenarios"]["val"], tc["eval"]["T"])
    return {**v, "worst": val_worst(run, u)} if tc["robust"]["select"] == "attack" else v


def selection_limit(tc: dict, v0: dict) -> float | None:
    """The validation cost limit of the robust selection (``robust.slack`` times the starting
    gains' validation ``v0``; inf without slack), or None under the nominal selection."""
    if tc["robust"]["select"] != "attack":
        return None
    slack = tc["robust"]["slack"]
    return slack * v0["total"] if slack else math.inf


def _lists(u: dict) -> dict:
    return {k: np.asarray(a).tolist() for k, a in u.items()}


def _arrays(u: dict, dtypes: dict) -> dict:
    return {k: jnp.asarray(np.asarray(a), dtypes[k]) for k, a in u.items()}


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
    o = tc["optim"]
    opt = make_optimizer(tc)
    u0 = start_u(run, u_start)
    dtypes = {k: a.dtype for k, a in u0.items()}
    state = init_state(opt, u0, tc["cost"]["w_chatter"])
    ck = out / "checkpoint.npz"
    if resume and ck.exists():
        state = _restore(ck, state)
        run.log(f"resuming at step {state.step} from {ck}")
    t0 = time.perf_counter() - (state.history[-1]["wall_s"] if state.history else 0.0)
    on_attack = tc["robust"]["select"] == "attack"
    limit = None
    if state.best is None or on_attack:  # the starting gains are the first candidate
        run.log(
            f"validating the starting gains on {tc['scenarios']['val']} scenarios of {tc['eval']['T']:g} s "
            "(compiling the evaluator first: cached next time)"
        )
        v0 = validate_gains(run, u0)
        if state.best is None:
            state = state._replace(best={"step": 0, "val": v0, "u": _lists(u0)})
        limit = selection_limit(tc, v0)
    horizon = None
    while state.step < o["steps"]:
        if run.horizon(state.step) != horizon:
            horizon = run.horizon(state.step)
            run.log(
                f"step {state.step + 1}: compiling the gradient at horizon {horizon:g} s "
                "(once per horizon; cached next time)"
            )
        loss, terms, g = run.value_and_grad(state.u, state.step, state.w_chatter)
        state, row = train_step(state, Gradient(run.horizon(state.step), loss, terms, g), opt)
        step = state.step
        if step % o["val_every"] == 0 or step == o["steps"]:
            v = validate_gains(run, state.u)
            state, row = after_validation(state, v, row, tc, dtypes, limit)
            if row["rolled_back"]:
                best = state.best
                assert best is not None
                run.log(
                    f"step {step}: validation {v['total']:.4g} with {v['failures']} diverged "
                    f"(best {best['val']['total']:.4g} at step {best['step']}): rolled back to "
                    f"the best gains, step size x{state.lr_scale:g}"
                )
        row["wall_s"] = time.perf_counter() - t0
        state = state._replace(
            history=[*state.history, row],
            gains_history=[
                *state.gains_history,
                {k: a.tolist() for k, a in gain_values(state.u, params).items()},
            ],
        )
        if step % o["checkpoint_every"] == 0 or step == o["steps"]:
            _save(out, state)
        if progress is not None:
            progress(row, o["steps"])
        if step >= 10 and row["skipped"] > o["max_skip_share"] * step:
            _save(out, state)
            raise TuningError(
                f"stopped at step {step}: {row['skipped']} of {step} steps had a "
                f"non-finite gradient (more than optim.max_skip_share = "
                f"{o['max_skip_share']}); try a smaller optim.lr or the 'smooth' surrogate"
            )
    _write_history(out / "history.csv", state.history)
    write_gains_history(out / "gains_history.npz", state.gains_history)
    assert state.best is not None  # the first validation sets it
    return {
        "u": _arrays(state.best["u"], dtypes),
        "step": state.best["step"],
        "val": state.best["val"],
        "final_u": state.u,
        "history": state.history,
    }


def write_gains_history(path: Path, gh: list):
    """``gains_history.npz``: per gain, its values after every step (rows of ``gh``)."""
    write_npz(path, **{k: np.asarray([h[k] for h in gh]) for k in gh[0]} if gh else {})


def _save(out: Path, state: TrainState):
    """``checkpoint.npz`` and ``history.csv`` of ``state``."""
    arrays = {
        "step": np.asarray(state.step),
        "lr_scale": np.asarray(state.lr_scale),
        "w_chatter": np.asarray(state.w_chatter),
        **{f"u.{k}": np.asarray(v) for k, v in state.u.items()},
        **{f"opt.{i}": np.asarray(a) for i, a in enumerate(jax.tree.leaves(state.opt_state))},
        "best": np.asarray(json.dumps(state.best)),
        "history": np.asarray(json.dumps(state.history)),
        "gains_history": np.asarray(json.dumps(state.gains_history)),
    }
    write_npz(out / "checkpoint.npz", **arrays)
    _write_history(out / "history.csv", state.history)


def _restore(path: Path, template: TrainState) -> TrainState:
    """The state of a checkpoint; ``template`` (a fresh state) gives the optimiser state's
    structure and dtypes."""
    z = np.load(path, allow_pickle=False)
    leaves, treedef = jax.tree.flatten(template.opt_state)
    opt_state = jax.tree.unflatten(
        treedef, [jnp.asarray(z[f"opt.{i}"]).astype(leaf.dtype) for i, leaf in enumerate(leaves)]
    )
    return TrainState(
        step=int(z["step"]),
        u={k: jnp.asarray(z[f"u.{k}"]) for k in template.u},
        opt_state=opt_state,
        best=json.loads(str(z["best"])),
        lr_scale=float(z["lr_scale"]),
        w_chatter=float(z["w_chatter"]),
        history=json.loads(str(z["history"])),
        gains_history=json.loads(str(z["gains_history"])),
    )


def _write_history(path, history, fields=HISTORY):
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=fields, lineterminator="\n")
    w.writeheader()
    for r in history:
        w.writerow({k: ("" if r.get(k) is None else r[k]) for k in fields})
    atomic_write(path, buf.getvalue())
