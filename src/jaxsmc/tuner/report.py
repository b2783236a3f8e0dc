"""What a tuning run reports: the held-out comparison of candidate gains on the ``test`` split
(:func:`heldout`, :func:`heldout_markdown`), the tuned gains as a gains file (:func:`gains_toml`)
and the run's ``report.md`` (:func:`report_markdown`)."""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from ..io import toml_dumps
from ..sim.gains_file import airframe_hash
from . import reparam as R
from .config import base_raw
from .cost import make_cost, normalizers
from .run import Run


def heldout(run: Run, candidates: dict) -> dict:
    """Exact-controller metrics on the test split: per candidate, mean and 95th percentile of the
    tracking cost (paper = 1), chattering (paper = 1), effort (paper = 1) and position convergence
    time, and the failure rate."""
    n, T = run.tc.scenarios.test, run.tc.eval.T
    norm = run.norm("test", n, T)
    cost = make_cost(run.tc, norm)
    # both tracking measures, each normalised by the paper gains' mean (the cost's is "tracking")
    kinds = {}
    for kind in ("ise", "itae"):
        tk = dataclasses.replace(run.tc, cost=dataclasses.replace(run.tc.cost, tracking=kind))
        kinds[kind] = make_cost(tk, normalizers(run.evaluate(run.u0, "test", n, T), tk))
    out = {}
    for name, u in candidates.items():
        m = run.evaluate(u, "test", n, T)
        _, terms = cost(jax.tree.map(jnp.asarray, m))
        for kind, c in kinds.items():
            terms[f"tracking_{kind}"] = c(jax.tree.map(jnp.asarray, m))[1]["tracking"]
        terms = jax.tree.map(np.asarray, terms)
        ok = ~np.asarray(m.diverged)
        conv = np.where(np.asarray(m.converged)[:3].all(0), np.asarray(m.conv_time)[:3].max(0), np.nan)
        row: dict[str, Any] = {"failure_rate": float(1 - ok.mean())}
        for k in ("tracking", "tracking_ise", "tracking_itae", "chatter", "effort"):
            v = terms[k][ok]
            row[k] = {
                "mean": float(v.mean()) if v.size else None,
                "p95": float(np.percentile(v, 95)) if v.size else None,
            }
        c = conv[ok & np.isfinite(conv)]
        row["conv_time"] = {
            "mean": float(c.mean()) if c.size else None,
            "p95": float(np.percentile(c, 95)) if c.size else None,
            "converged_share": float(np.isfinite(conv[ok]).mean()) if ok.any() else None,
        }
        out[name] = row
    return out


def heldout_markdown(table: dict, n: int, T: float, tracking: str = "ise") -> str:
    """The held-out table; ``tracking`` names the cost's measure (the one the tuning minimised)."""
    f = lambda v: "—" if v is None else f"{v:.3f}"  # noqa: E731
    lines = [
        f"Held-out comparison: {n} `test` scenarios, {T:g} s, exact controller. Tracking (ISE "
        "and ITAE, both position + attitude as in the cost; the tuning minimised "
        f"{tracking.upper()}), chattering and effort are normalised by the starting gains' means "
        "on the same scenarios (= 1.000; the paper gains unless `base.gains` names others); "
        "convergence time is the last position channel's, over scenarios whose x, y, z all "
        "settle.",
        "",
        "| gains | tracking ISE mean | tracking ISE p95 | tracking ITAE mean | tracking ITAE p95 "
        "| chattering mean | chattering p95 | effort mean "
        "| conv. time mean (s) | conv. time p95 (s) | failure rate |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, r in table.items():
        lines.append(
            f"| {name} | {f(r['tracking_ise']['mean'])} | {f(r['tracking_ise']['p95'])} | "
            f"{f(r['tracking_itae']['mean'])} | {f(r['tracking_itae']['p95'])} | "
            f"{f(r['chatter']['mean'])} | {f(r['chatter']['p95'])} | {f(r['effort']['mean'])} | "
            f"{f(r['conv_time']['mean'])} | {f(r['conv_time']['p95'])} | "
            f"{r['failure_rate']:.2%} |"
        )
    return "\n".join(lines) + "\n"


def _shortest(v) -> float:
    """The float whose shortest decimal is that of ``v`` in its own dtype (numpy's ``str`` of a
    float32 is the shortest string that reads back to it)."""
    return float(str(np.asarray(v)[()]))


def gains_toml(run: Run, u: dict | None, note: str) -> str:
    """A gains file (``--gains``) holding every gain of the tuned config (``u`` None: the starting
    gains themselves, not their round trip through the tuning's parametrisation, which moves
    them by an ulp), each value written at the precision it was computed in (the shortest decimal
    that reads back to the same float32 or float64: ``0.9``, not ``0.8999999761581421``)."""
    cfg = run.cfg(run.tc.eval.T)
    if u is not None:
        cfg = R.apply(cfg, run.params, u)
    gains = {k: [_shortest(v) for v in np.asarray(a)] for k, a in cfg.gains.items()}
    out: dict[str, Any] = {"gains": gains}
    own = [p.name for p in run.params if p.name not in cfg.gains]  # the controller's own (wn)
    if own:
        out["controller"] = {k: _shortest(np.asarray(getattr(cfg.controller_leaves, k))) for k in own}
    raw = base_raw(run.tc)
    out["meta"] = {
        "surface": run.controller,
        "controller": raw["controller"]["kind"],
        "airframe": run.tc.base.preset,
        "airframe_hash": airframe_hash(raw),
        "note": note,
    }
    return toml_dumps(out)


def report_markdown(run: Run, result: dict, es: dict | None, heldout_md: str, start: str) -> str:
    """``report.md`` of a run: what was tuned and how, the best step (``result``, what
    :func:`jaxsmc.tuner.loop.train` returned), the gradient-free baseline's set-up (``es``, what
    :func:`jaxsmc.tuner.baselines.run_baseline` returned, or None), the
    held-out table (``heldout_md``) and the figures; ``start`` names the starting gains."""
    tc = run.tc
    steps, batch = tc.optim.steps, run.pad(tc.scenarios.batch)
    val_start = run.cost_of(run.u0, "val", tc.scenarios.val, tc.eval.T)["total"]
    r = tc.robust
    if r.method == "cmaes":
        how = (
            f"CMA-ES min-max (jaxsmc.tuner.robust_es): {steps} generations from sigma0 "
            f"{r.sigma0:g}, on the worst '{r.attack_cost}' of a pool of {run.pad(r.pool)} "
            f"attacked points (refreshed every {r.every} generations by {r.attack_starts} starts x "
            f"{r.attack_steps} iterations) with {batch} training scenarios' chattering and cost as "
            f"constraints (penalty {r.penalty:g})"
        )
    else:
        how = (
            f"{steps} steps of {batch} scenarios ({steps * batch} rollouts), surrogate "
            f"'{tc.optim.surrogate}', {tc.optim.gradient} mode"
        )
    rep = [
        "# Tuning report",
        "",
        f"Tuned: {', '.join(p.name for p in run.params)} of "
        f"{run.controller} on '{tc.scenarios.family}' scenarios; {how}. Best on validation at "
        f"step {result['step']} (val cost {result['val']['total']:.3f}; {start} = {val_start:.3f}).",
        ""
        if es is None
        else f"{es['label']}: {es['iters']} iterations, {es['rollouts']} rollouts, set-up {es['setup']}.",
        "",
        heldout_md,
        "![loss](fig_loss.png)",
        "",
        "![gains](fig_gains.png)",
        "",
        "![before/after](before_after/fig_b_position_errors.png)",
        "",
        "![inputs](before_after/fig_g_inputs.png)",
        "",
    ]
    return "\n".join(rep)
