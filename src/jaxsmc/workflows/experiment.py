"""The paper's experiment and single runs: simulate, collect numpy results, write tables.

``run(raw)`` simulates one validated configuration with the full trajectory; ``compare(raw)`` runs
the three surfaces on it. Results are plain dicts of numpy arrays so they can be written, plotted
and compared without JAX.
"""

from __future__ import annotations

import copy
import csv
import functools
import io
from pathlib import Path

import jax
import numpy as np

from ..batch.scenarios import apply
from ..control import references
from ..io import atomic_write, metrics_dict
from ..sim import config
from ..sim.built import build
from ..sim.metrics import ERROR_CHANNELS, INPUT_CHANNELS
from ..sim.rollout import rollout, simulate

SURFACE_LABELS = {"itsmc": "ASTITSMC", "lsmc": "ASTLSMC", "tsmc": "ASTTSMC"}


def controller_label(raw: dict) -> str:
    """The controller's name in printed lines and figures: the paper's for its surfaces
    (ASTITSMC, ...), the surface's own for another one, else the controller kind's (PID)."""
    c = raw["controller"]
    if c.get("surface"):
        return SURFACE_LABELS.get(c["surface"], c["surface"])
    return c.get("kind", "controller").upper()


def run(raw: dict, scenario=None, apply_fn=apply) -> dict:
    """Simulate a validated raw config (optionally one scenario of :mod:`jaxsmc.batch.scenarios` on top,
    or another batch of one that ``apply_fn(cfg, scenario)`` turns into a config);
    return numpy ``t, x, U, e, S, zeta1, valid``, the actuator's logged ``actuator`` dict (rotor
    speeds, thrusts, saturation; empty for the ideal actuator), ``metrics`` (a JSON-ready dict),
    ``t_div`` (None if it did not diverge) and the reference samples ``r``."""
    cfg = build(raw)
    if scenario is None:
        res = simulate(cfg)
        tr = jax.tree.map(np.asarray, res.traj)
    else:
        res = _simulate_scenario(cfg, scenario, apply_fn)
        tr = jax.tree.map(lambda a: np.asarray(a)[..., 0] if np.ndim(a) > 1 else np.asarray(a), res.traj)
        res = res._replace(metrics=jax.tree.map(lambda a: np.asarray(a)[..., 0], res.metrics))
    r = np.asarray(jax.vmap(lambda t: references.at(cfg.reference, t)[0])(tr.t))
    met = metrics_dict(res.metrics)
    return dict(
        t=tr.t,
        x=tr.x,
        U=tr.U,
        e=tr.e,
        S=tr.S,
        zeta1=tr.zeta1,
        valid=tr.valid,
        actuator=dict(tr.actuator),
        r=r,
        metrics=met,
        t_div=met["t_div"],
    )


@functools.partial(jax.jit, static_argnums=2)
def _simulate_scenario(cfg, scenario, apply_fn):
    return rollout(apply_fn(cfg, scenario))


def with_surface(raw: dict, surface: str) -> tuple[dict, str | None]:
    """``raw`` with the sliding surface ``surface``, validated, and a note when the preset's
    anti-windup cannot act on it: ``conditioned`` needs the ITSMC integral, so a surface without
    one gets ``backcalc`` (back-calculation on the switching law's integral) instead."""
    r = copy.deepcopy(raw)
    r["controller"]["surface"] = surface
    note = None
    if r["controller"].get("anti_windup") == "conditioned" and surface != "itsmc":
        r["controller"]["anti_windup"] = "backcalc"
        note = f"{surface}: anti_windup 'backcalc' (the preset's 'conditioned' needs the ITSMC integral)"
    return config.validate(r), note


def compare(raw: dict, surfaces=("itsmc", "lsmc", "tsmc")) -> dict:
    """Run each surface on ``raw`` (everything else unchanged but an anti-windup the surface cannot
    use, :func:`with_surface`, said on the console); returns label → :func:`run` result."""
    chosen = [with_surface(raw, s) for s in surfaces]  # every config checked before any run
    for _, note in chosen:
        if note is not None:
            print(f"note: {note}")
    return {SURFACE_LABELS[s]: run(r) for s, (r, _) in zip(surfaces, chosen)}


COLUMNS = [
    "controller",
    "channel",
    "status",
    "conv_time",
    "rmse",
    "iae",
    "itae",
    "peak",
    "tv_rate",
    "hf_share",
    "effort",
]


def table_rows(results: dict) -> list[dict]:
    """One row per (controller, channel): tracking metrics for error channels, chattering
    (``tv_rate``, ``hf_share``) and ``effort`` for input channels."""
    rows = []
    for name, res in results.items():
        m = res["metrics"]
        status = f"diverged at {m['t_div']:.3f} s" if m["diverged"] else "ok"
        for ch in ERROR_CHANNELS:
            e = m["errors"][ch]
            rows.append(
                dict(
                    controller=name,
                    channel=ch,
                    status=status,
                    conv_time=e["conv_time"],
                    rmse=e["rmse"],
                    iae=e["iae"],
                    itae=e["itae"],
                    peak=e["peak"],
                )
            )
        for ch in INPUT_CHANNELS:
            u = m["inputs"][ch]
            rows.append(
                dict(
                    controller=name,
                    channel=ch,
                    status=status,
                    peak=u["peak"],
                    tv_rate=u["tv_rate"],
                    hf_share=u["hf_share"],
                    effort=u["effort"],
                )
            )
    return rows


def _fmt(v, key, row):
    if v is None:
        return "not converged" if key == "conv_time" and row["channel"] in ERROR_CHANNELS else ""
    if isinstance(v, str):
        return v
    return f"{v:.4g}"


def write_tables(results: dict, outdir: str | Path, horizon: float) -> list[Path]:
    """Write ``table.csv`` and ``table.md``. Metrics of a diverged run cover its valid part only
    (the status column says so); a tracking channel that never settles reads "not converged"."""
    rows = table_rows(results)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=COLUMNS, lineterminator="\n")
    w.writeheader()
    for row in rows:
        w.writerow({k: ("" if row.get(k) is None else row.get(k)) for k in COLUMNS})
    paths = [atomic_write(Path(outdir) / "table.csv", buf.getvalue())]
    md = [
        f"Metrics over the valid part of each run (horizon {horizon:g} s). conv_time: first time "
        "after which |e| stays under the tolerance; tv_rate: total variation of the input per "
        "second (chattering index); hf_share: share of input power above the cut-off; effort: "
        "∫U² dt.",
        "",
    ]
    md.append("| " + " | ".join(COLUMNS) + " |")
    md.append("|" + "---|" * len(COLUMNS))
    for row in rows:
        md.append("| " + " | ".join(_fmt(row.get(k), k, row) for k in COLUMNS) + " |")
    paths.append(atomic_write(Path(outdir) / "table.md", "\n".join(md) + "\n"))
    return paths
