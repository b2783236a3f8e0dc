r"""Per-scenario result tables and their summary statistics.

Every metric of :class:`~jaxsmc.sim.metrics.Metrics` becomes columns named ``metric.channel``
(``rmse.x``, ``tv_rate.U2``, ...). The summary gives, over the scenarios that did **not** diverge,
mean, std, 5th/50th/95th percentiles and the worst case (maximum: every metric here is
better when smaller); ``conv_time`` is summarised over scenarios where that channel converged and
its ``converged`` share is reported. Diverged scenarios are counted in the failure rate and listed
with their index, seed and divergence time; their metrics enter no statistic.
"""

from __future__ import annotations

import csv
import io

import numpy as np

from ..sim.metrics import ERROR_CHANNELS, INPUT_CHANNELS, Metrics

PER_ERROR = ("rmse", "ise", "iae", "itae", "peak_e", "conv_time", "zeta1_end")
PER_INPUT = ("tv_rate", "tv_head", "hf_share", "effort", "peak_U")


def columns(m: Metrics) -> dict[str, np.ndarray]:
    """Flat per-scenario metric columns (trailing axis = scenarios)."""
    cols = {"diverged": np.asarray(m.diverged), "t_div": np.asarray(m.t_div)}
    for name in PER_ERROR:
        if getattr(m, name) is None:  # a controller's extra it does not have
            continue
        for i, ch in enumerate(ERROR_CHANNELS):
            cols[f"{name}.{ch}"] = np.asarray(getattr(m, name))[i]
    for i, ch in enumerate(ERROR_CHANNELS):
        cols[f"converged.{ch}"] = np.asarray(m.converged)[i]
    for name in PER_INPUT:
        for j, ch in enumerate(INPUT_CHANNELS):
            cols[f"{name}.{ch}"] = np.asarray(getattr(m, name))[j]
    cols["sat_share"] = np.asarray(m.sat_share)[0]
    cols["rmse.position"] = np.sqrt(np.sum(np.asarray(m.rmse)[:3] ** 2, axis=0))
    cols["rmse.attitude"] = np.sqrt(np.sum(np.asarray(m.rmse)[3:] ** 2, axis=0))
    return cols


def _stats(v: np.ndarray) -> dict:
    if v.size == 0:
        return {"n": 0, "mean": None, "std": None, "p5": None, "p50": None, "p95": None, "worst": None}
    p5, p50, p95 = np.percentile(v, [5, 50, 95])
    return {
        "n": int(v.size),
        "mean": float(np.mean(v)),
        "std": float(np.std(v)),
        "p5": float(p5),
        "p50": float(p50),
        "p95": float(p95),
        "worst": float(np.max(v)),
    }


def summarize(m: Metrics, index: np.ndarray, seed: np.ndarray) -> dict:
    """Summary statistics of a batch (formulas in the module docstring)."""
    cols = columns(m)
    div = cols["diverged"].astype(bool)
    ok = ~div
    stats = {}
    for name, v in cols.items():
        if name in ("diverged", "t_div") or name.startswith("converged."):
            continue
        keep = ok.copy()
        if name.startswith("conv_time."):
            keep &= cols["converged." + name.split(".", 1)[1]].astype(bool)
        stats[name] = _stats(np.asarray(v, np.float64)[keep])
    conv = {ch: float(np.mean(cols[f"converged.{ch}"][ok])) if ok.any() else None for ch in ERROR_CHANNELS}
    failures = [
        {"index": int(i), "seed": int(s), "t_div": float(t)}
        for i, s, t in zip(index[div], seed[div], cols["t_div"][div])
    ]
    return {
        "n": int(div.size),
        "n_diverged": int(div.sum()),
        "failure_rate": float(div.mean()),
        "converged_share": conv,
        "metrics": stats,
        "diverged": failures,
    }


def to_csv(cols: dict[str, np.ndarray]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    names = list(cols)
    w.writerow(names)
    n = len(next(iter(cols.values())))
    arrays = [np.asarray(cols[k]) for k in names]
    for r in range(n):
        w.writerow([_cell(a[r]) for a in arrays])
    return buf.getvalue()


def _cell(v):
    if isinstance(v, (np.bool_, bool)):
        return int(v)
    if isinstance(v, (np.integer, int)):
        return int(v)
    v = float(v)
    return "" if not np.isfinite(v) else repr(v)


KEY_METRICS = (
    "rmse.position",
    "rmse.attitude",
    "iae.x",
    "iae.y",
    "iae.z",
    "conv_time.y",
    "tv_rate.U1",
    "tv_rate.U2",
    "tv_rate.U3",
    "effort.U1",
    "sat_share",
)


def to_markdown(s: dict, title: str = "Evaluation summary") -> str:
    lines = [
        f"# {title}",
        "",
        f"{s['n']} scenarios, {s['n_diverged']} diverged (failure rate {s['failure_rate']:.2%}). "
        "Statistics over the scenarios that did not diverge.",
        "",
        "| metric | n | mean | std | p5 | p50 | p95 | worst |",
        "|---|---|---|---|---|---|---|---|",
    ]
    f = lambda v: "—" if v is None else f"{v:.4g}"  # noqa: E731
    for name, st in s["metrics"].items():
        lines.append(
            f"| {name} | {st['n']} | "
            + " | ".join(f(st[k]) for k in ("mean", "std", "p5", "p50", "p95", "worst"))
            + " |"
        )
    lines += [
        "",
        "Share of non-diverged scenarios whose error settled under the tolerance: "
        + ", ".join(f"{ch} {f(v)}" for ch, v in s["converged_share"].items()),
        "",
    ]
    if s["diverged"]:
        lines += ["## Diverged scenarios", "", "| index | seed | t_div (s) |", "|---|---|---|"]
        lines += [f"| {d['index']} | {d['seed']} | {d['t_div']:.3f} |" for d in s["diverged"]]
    return "\n".join(lines) + "\n"
