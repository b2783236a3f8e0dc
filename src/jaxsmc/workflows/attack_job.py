"""The attack job, :func:`run_attack`: search a bounded disturbance set for the scenarios that
maximise a cost of the closed loop (:mod:`jaxsmc.robust`), by each method at the same rollout
budget; write the worst scenarios as TOML, the history, the table of the worst cost against the
budget and the figures. :func:`run_replay_scenario` re-runs one exported scenario.

An interrupted attack keeps what it found: the worst scenarios so far are exported and
``attack_state.npz`` holds where each method was, so that the same call with ``resume`` continues.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Callable
from pathlib import Path

import jax
import numpy as np

from ..batch import families
from ..batch.evaluate import select_devices
from ..distributed import is_writer, share
from ..io import atomic_write, toml_dumps, write_json, write_npz
from ..robust import attack as A
from ..robust import costs as C
from ..robust import export as X
from ..robust import sets as Z
from ..sim.built import build
from ..sim.config import ConfigError
from ..sim.files import read_toml
from ..sim.rollout import rollout, simulate
from . import experiment

STATE = "attack_state.npz"
MANIFEST = "attack.json"


class AttackStopped(KeyboardInterrupt):
    """An attack stopped by an interrupt; the worst scenarios so far are in ``out/worst`` (when
    ``exported``, else only in its state) and the same call with ``resume=True`` continues."""

    def __init__(self, out: Path, method: str, rollouts: int, exported: bool = True):
        where = out / ("worst" if exported else STATE)
        super().__init__(f"{method} stopped after {rollouts} rollouts; worst so far in {where}")
        self.out, self.method, self.rollouts = out, method, rollouts


def nominal_scale(cfg) -> dict:
    """The cost scale (:mod:`jaxsmc.robust.costs`): the nominal run's chattering index ``tv0``
    (the config's own disturbance, no mismatch) and the horizon ``T``."""
    m = simulate(cfg, store=False).metrics
    return {"tv0": [float(v) for v in np.asarray(m.tv_rate)], "T": float(cfg.sim.T)}


def _save_state(out: Path, results: dict, partial: dict | None):
    """Write where each method stands into ``out/attack_state.npz`` (process 0 only)."""
    if not is_writer():
        return
    arrays, meta = {}, {}
    for method, (worst, hist, done) in results.items():
        meta[method] = {"history": hist, "done": done}
        arrays[f"{method}.values"] = worst.values
        for k, v in _fields(worst.points):
            arrays[f"{method}.p.{k}"] = v
    if partial is not None:
        meta[partial["method"]]["iter"] = partial["iter"]
        if "points" in partial:
            for k, v in _fields(partial["points"]):
                arrays[f"{partial['method']}.cur.{k}"] = v
    arrays["meta"] = np.asarray(json.dumps(meta))
    write_npz(out / STATE, **arrays)


def _fields(p: Z.Point):
    return [(k, np.asarray(getattr(p, k))) for k in (*Z.FLOATS, "seed")]


def _point(z, prefix) -> Z.Point:
    return Z.Point(**{k: np.asarray(z[f"{prefix}.{k}"]) for k in (*Z.FLOATS, "seed")})


def _load_state(out: Path, keep: int) -> dict:
    z = np.load(out / STATE, allow_pickle=False)
    meta = json.loads(str(z["meta"]))
    res = {}
    for method, m in meta.items():
        w = A.Worst(keep, np.asarray(z[f"{method}.values"]), _point(z, f"{method}.p"))
        entry = {"worst": w, "history": m["history"], "done": m["done"]}
        if "iter" in m:
            entry["iter"] = m["iter"]
        if f"{method}.cur.seed" in z.files:
            entry["points"] = _point(z, f"{method}.cur")
        res[method] = entry
    return res


def _rescore(ctx: A.Context, worst: A.Worst) -> np.ndarray:
    """Exact cost of the kept points, re-evaluated together (what the exported files report)."""
    assert worst.points is not None  # the caller skips a search that kept no points
    n = worst.points.n
    nd = len(ctx.devices)
    pad = math.ceil(n / nd) * nd
    idx = np.arange(pad) % n
    return ctx.forward(Z.take(jax.tree.map(np.asarray, worst.points), idx))[:n]


def budget_table(history: list[dict], starts: int, budget: int, cost: str) -> str:
    """Markdown: the worst cost each method found within budgets of 1, 2, 4, ... populations and
    the full budget, with the seconds it took."""
    marks = sorted({*(starts * 2**i for i in range(int(math.log2(max(budget // starts, 1))) + 1)), budget})
    methods = list(dict.fromkeys(r["method"] for r in history))
    lines = [
        f"Worst {cost} found against the rollout budget (seconds of search on this host in brackets, "
        "compilation excluded).",
        "",
        "| rollouts | " + " | ".join(methods) + " |",
        "|---|" + "---|" * len(methods),
    ]
    for b in marks:
        cells = []
        for m in methods:
            rows = [r for r in history if r["method"] == m and r["rollouts"] <= b]
            cells.append("—" if not rows else f"{rows[-1]['worst']:.5g} ({rows[-1]['seconds']:.0f} s)")
        lines.append(f"| {b} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _history_csv(history: list[dict]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=["method", "rollouts", "seconds", "worst"], lineterminator="\n")
    w.writeheader()
    for r in history:
        w.writerow(r)
    return buf.getvalue()


def run_attack(
    raw: dict,
    out: str | Path,
    *,
    dset: Z.DisturbanceSet,
    cost: str = "itae",
    methods: tuple = A.METHODS,
    budget: int = 4096,
    starts: int = 256,
    seed: int = 0,
    keep: int = 5,
    lr: float = 0.1,
    sigma0: float = 0.2,
    popsize: int = 0,
    devices: int | None = None,
    resume: bool = False,
    figures: bool = True,
    log: Callable[[str], None] = print,
    progress: Callable | None = None,
) -> dict:
    """Attack the validated config ``raw`` (its gains) in the set ``dset``: each of ``methods``
    spends ``budget`` rollouts maximising ``cost`` with batches of ``starts``. Writes into
    ``out``: ``worst/<method>_<rank>.toml`` (the ``keep`` worst of each method, replayable),
    ``history.csv``, ``table.md``, ``summary.json``, ``fig_cost_vs_budget.png`` and
    ``fig_worst_trajectories.png``. Returns ``worst`` (method -> worst cost), ``table`` and
    ``paths``; an interrupt raises :class:`AttackStopped` after saving. In a run of several
    processes (:mod:`jaxsmc.distributed`) every process runs every evaluation of every method (the
    same seeds and the same gathered costs give every process the same points) and gets the same
    worst costs; process 0 alone reads and writes ``out``."""
    C.get(cost)
    for m in methods:
        if m not in A.METHODS:
            raise ConfigError(f"unknown method {m!r}; known: {', '.join(A.METHODS)}")
    if keep < 1:
        raise ConfigError(f"--keep {keep}: must be at least 1")
    A.check_budget(budget, starts)
    if dset.airframe:  # every draw must hover, on a rotor airframe
        families.check_airframe(families.validate_spec({"airframe": dset.airframe_spec}), raw)
    devs = select_devices(devices)
    out = Path(out)
    cfg = build(raw)
    dtype = str(cfg.x0.dtype)
    manifest = {
        "config": raw,
        "set": dset.to_toml(),
        "cost": cost,
        "methods": list(methods),
        "budget": budget,
        "starts": starts,
        "seed": seed,
        "lr": lr,
        "sigma0": sigma0,
        "popsize": popsize,
        "dtype": dtype,
    }
    # process 0 owns the directory; the other processes of a distributed run get its state
    prior = share(lambda: _prior(out, manifest, resume, keep))
    scale = nominal_scale(cfg)
    ctx = A.Context(cfg, dset, cost, scale, devs, starts)
    log(
        f"attacking {experiment.controller_label(raw)} ({dset.dim()} coordinates per scenario) for the "
        f"worst {cost}: {', '.join(methods)}, {budget} rollouts each in batches of {starts}, "
        f"{len(devs)} {devs[0].platform} device(s), {dtype}"
    )
    results = {}
    for m in methods:
        p = prior.get(m)
        if p is not None and p["done"]:
            results[m] = (p["worst"], p["history"], True)
            continue
        kw = {
            "seed": seed,
            "keep": keep,
            "lr": lr,
            "sigma0": sigma0,
            "popsize": popsize,
            "progress": progress,
        }
        if p is not None:
            kw["resume"] = p
        kind = "grad" if m == "gradient" else "fwd"
        if kind not in ctx.compile_seconds:
            log(f"{m}: compiling the {'gradient' if kind == 'grad' else 'forward'} of {starts} rollouts ...")
            ctx.ready(kind, starts)
            log(f"{m}: compiled in {ctx.compile_seconds[kind]:.0f} s; searching")
        try:
            worst, hist = A.run_method(ctx, m, budget, **kw)
        except A.AttackInterrupted as stop:
            results[m] = (stop.worst, stop.history, False)
            _save_state(out, results, {"method": m, **stop.state})
            # re-scoring is collective: the other processes, interrupted elsewhere, cannot join
            # it; a distributed attack's worst are exported when it is resumed
            exported = stop.worst.values is not None and jax.process_count() == 1
            if exported:
                _export(ctx, raw, results, out, dtype)
            raise AttackStopped(out, m, stop.state["rollouts"], exported) from None
        results[m] = (worst, hist, True)
        _save_state(out, results, None)
    paths = _export(ctx, raw, results, out, dtype)
    history = [r for _, h, _ in results.values() for r in h]
    table = budget_table(history, starts, budget, cost)
    summary = {
        m: {"worst": float(w.values[0]), "rollouts": h[-1]["rollouts"], "seconds": h[-1]["seconds"]}
        for m, (w, h, _) in results.items()
    }
    compile_s = {k: round(v, 1) for k, v in ctx.compile_seconds.items()}
    found = {m: s["worst"] for m, s in summary.items()}
    if not is_writer():
        return {"worst": found, "table": table, "paths": []}
    paths += [
        atomic_write(out / "history.csv", _history_csv(history)),
        atomic_write(out / "table.md", table),
        write_json(
            out / "summary.json",
            {"cost": cost, "scale": scale, "methods": summary, "compile_seconds": compile_s},
        ),
    ]
    if figures:
        from ..robust import plots as RP

        paths.append(RP.cost_vs_budget(history, cost, out))
        paths.append(_trajectory_figure(raw, dset, results, out))
    return {"worst": found, "table": table, "paths": paths}


def _prior(out: Path, manifest: dict, resume: bool, keep: int) -> dict:
    """Where each method of the attack in ``out`` stood (``resume``: it must be an interrupted
    attack with the same ``manifest``), or nothing for a new attack (``out`` must hold none);
    writes the manifest."""
    prior = {}
    if resume:
        if not (out / MANIFEST).exists() or not (out / STATE).exists():
            raise ConfigError(f"--resume {out}: no interrupted attack there ({MANIFEST}, {STATE})")
        if json.loads((out / MANIFEST).read_text()) != json.loads(json.dumps(manifest)):
            raise ConfigError(f"--resume {out}: that attack was made with other settings")
        prior = _load_state(out, keep)
    elif (out / STATE).exists():
        raise ConfigError(f"{out} already holds an attack; continue it with --resume or choose another --out")
    write_json(out / MANIFEST, manifest)
    return prior


def _export(ctx: A.Context, raw: dict, results: dict, out: Path, dtype: str) -> list[Path]:
    """Re-score each method's kept points (on every process) and write them as
    ``worst/<method>_<rank>.toml`` (process 0)."""
    paths = []
    for m, (worst, _, _) in results.items():
        if worst.values is None:
            continue
        vals = _rescore(ctx, worst)
        if not is_writer():
            continue
        order = np.argsort(-vals, kind="stable")
        pts = jax.tree.map(np.asarray, worst.points)
        for rank, i in enumerate(order):
            table = X.scenario_dict(
                ctx.dset,
                pts,
                int(i),
                raw=raw,
                cost=ctx.cost if isinstance(ctx.cost, str) else getattr(ctx.cost, "__name__", "custom"),
                value=float(vals[i]),
                scale=ctx.scale,
                method=m,
                rank=rank,
                dtype=dtype,
            )
            paths.append(X.write(out / "worst" / f"{m}_{rank:02d}.toml", table))
    return paths


def _trajectory_figure(raw, dset, results, out):
    """The worst scenario of each method, re-simulated with its trajectory."""
    from .. import plots

    runs = {}
    for m, (worst, _, _) in results.items():
        p = Z.take(jax.tree.map(np.asarray, worst.points), slice(0, 1))
        runs[f"{m} (worst {worst.values[0]:.4g})"] = experiment.run(raw, p, Z.applier(dset))
    return plots.replay_figure(runs, out, "fig_worst_trajectories.png")


def run_replay_scenario(path: str | Path, out: str | Path | None = None, figures: bool = True) -> dict:
    """Re-run the exported scenario ``path`` (its config, set and precision) with the full
    trajectory; writes ``trajectory.npz``, ``metrics.json``, ``replay.json`` (the cost and the
    reported value) and the figures into ``out`` (default: beside the file, ``<name>_replay``).
    Returns ``cost``, ``value`` (replayed), ``reported``, ``metrics`` and ``paths``."""
    path = Path(path)
    if read_toml(path, "scenario file").get("meta", {}).get("dtype") == "float64":
        jax.config.update("jax_enable_x64", True)
    sc = X.read(path)
    res = experiment.run(sc["raw"], sc["point"], Z.applier(sc["set"]))
    cfg = build(sc["raw"])
    value = float(np.asarray(_replay_cost(cfg, sc)))
    out = Path(out) if out else path.with_name(path.stem + "_replay")
    from .single import _write_run, paper_figures

    paths = _write_run(res, out)
    paths.append(
        write_json(out / "replay.json", {"cost": sc["cost"], "value": value, "reported": sc["value"]})
    )
    paths.append(atomic_write(out / "config.toml", toml_dumps(sc["raw"])))
    if figures:
        paths += paper_figures({f"{path.stem}": res}, out)
    return {
        "cost": sc["cost"],
        "value": value,
        "reported": sc["value"],
        "metrics": res["metrics"],
        "out": out,
        "paths": paths,
    }


def _replay_cost(cfg, sc: dict):
    """The cost of the file's one scenario, from a metrics-only rollout."""
    dt = cfg.x0.dtype
    scale = {"tv0": np.asarray(sc["scale"]["tv0"], dt), "T": np.asarray(sc["scale"]["T"], dt)}
    fn = jax.jit(
        lambda c, p: C.get(sc["cost"])(rollout(Z.apply(sc["set"], c, p), store=False).metrics, scale)
    )
    return fn(cfg, sc["point"])[0]
