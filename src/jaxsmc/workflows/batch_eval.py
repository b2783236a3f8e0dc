"""Batch evaluation over many scenarios, :func:`run_evaluate`: sharded over devices, in chunks
that are kept on disk so that an interrupted evaluation continues where it stopped, with the
per-scenario table, the summary, its figures and replays of the worst scenarios."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..batch import evaluate as E
from ..batch import families
from ..batch import long_horizon as LH
from ..batch import scenarios as S
from ..batch import summary as SM
from ..distributed import is_writer, share
from ..io import atomic_write, write_json, write_npz
from ..sim.built import build
from ..sim.config import ConfigError
from ..sim.metrics import Metrics
from . import experiment

MANIFEST = "manifest.json"  # what an evaluation directory holds: config, scenario set, chunking


class EvaluationInterrupted(KeyboardInterrupt):
    """An evaluation stopped by an interrupt; its ``saved`` finished chunks stay in ``chunk_dir``
    and the same call continues from them."""

    def __init__(self, chunk_dir: Path, saved: int):
        super().__init__(f"{saved} finished chunk(s) kept in {chunk_dir}")
        self.chunk_dir, self.saved = chunk_dir, saved


def read_manifest(eval_dir: str | Path) -> dict:
    """The manifest of an evaluation directory (config, spec, n, seed, split, chunk, dtype)."""
    path = Path(eval_dir) / MANIFEST
    if not path.exists():
        raise ConfigError(f"{eval_dir} is not an evaluation directory (no {MANIFEST})")
    return json.loads(path.read_text())


def run_evaluate(
    raw: dict,
    out: str | Path,
    *,
    scenarios: int,
    family: str = "mixed",
    split: str = "test",
    seed: int = 0,
    devices: int | None = None,
    chunk: int | None = None,
    memory_budget: int = 2 << 30,
    replays: int = 3,
    long_T: float = 0.0,
    long_starts: int = 8,
    log: Callable[[str], None] = print,
    progress: Callable | None = None,
) -> dict:
    """Evaluate the validated config ``raw`` on ``scenarios`` scenarios of ``split`` drawn from the
    scenario spec ``family`` with ``seed``, on the first ``devices`` devices (all if None), in
    chunks of ``chunk`` scenarios (default: as many as ``memory_budget`` bytes hold). Writes into
    ``out``: ``manifest.json``, the finished chunks (``chunks/``), ``results.npz`` and
    ``results.csv`` (per scenario), ``summary.json`` and ``summary.md``, the figures and the
    replays of the ``replays`` worst scenarios. An ``out`` holding chunks of the same evaluation
    is continued; one of another evaluation is an error. ``log`` gets the progress lines,
    ``progress`` each :class:`jaxsmc.batch.evaluate.Progress`. ``long_T`` > 0 adds the
    long-horizon check (:mod:`jaxsmc.batch.long_horizon`, ``long_starts`` rest starts over
    ``long_T`` s, ``long_horizon.json``). Returns ``summary``, ``resumed`` (chunks found),
    ``long_horizon`` (the check, or None), ``worst`` (:func:`worst_scenarios`, three) and
    ``paths``; an interrupt raises :class:`EvaluationInterrupted`. In a run of several processes
    (:mod:`jaxsmc.distributed`) every process computes its share of every chunk and gets the same
    summary; process 0 alone reads and writes ``out``."""
    spec = families.load_spec(family)
    families.check_airframe(spec, raw)
    if scenarios < 1:
        raise ConfigError(f"--scenarios must be positive, got {scenarios}")
    key = S.split_key(seed, split)  # validates the split name
    if memory_budget <= 0:
        raise ConfigError(f"--memory-budget must be positive, got {memory_budget}")
    devs = E.select_devices(devices)
    cfg = build(raw)
    long_cfg = _long_config(cfg, long_T, long_starts)  # checked before any computation
    dtype = str(cfg.x0.dtype)
    out = Path(out)
    chunk = chunk or E.chunk_size(
        scenarios, len(devs), E.bytes_per_scenario(cfg, S.sample(key, spec, 1)), memory_budget
    )
    if chunk % len(devs):
        raise ConfigError(f"--chunk {chunk} must be a multiple of the {len(devs)} device(s)")
    manifest = {
        "config": raw,
        "spec": spec.to_dict(),
        "n": scenarios,
        "seed": seed,
        "split": split,
        "chunk": chunk,
        "dtype": dtype,
    }
    chunk_dir = out / "chunks"
    # process 0 owns the directory; the other processes of a distributed run get its chunks
    done = share(lambda: _resume(out, manifest, chunk_dir, log))

    def save(i, met):
        if is_writer():
            write_npz(
                chunk_dir / f"chunk_{i:05d}.npz", **{k: v for k, v in met._asdict().items() if v is not None}
            )

    log(
        f"evaluating {scenarios} '{family}' scenarios of split '{split}' (seed {seed}) on "
        f"{len(devs)} {devs[0].platform} device(s), {dtype}, chunks of {chunk}"
    )
    try:
        scen, met = E.evaluate(
            cfg,
            spec,
            n=scenarios,
            seed=seed,
            split=split,
            devices=devs,
            chunk=chunk,
            done=done,
            on_chunk=save,
            progress=progress,
        )
    except KeyboardInterrupt:
        raise EvaluationInterrupted(chunk_dir, len(list(chunk_dir.glob("chunk_*.npz")))) from None
    cols = {**S.table(scen), **SM.columns(met)}
    summ = SM.summarize(met, np.asarray(scen.index), np.asarray(scen.seed))
    worst = worst_scenarios(cols, 3)
    long = None
    if long_cfg is not None:
        log(f"long-horizon check: {long_starts} rest starts over {long_T:g} s ...")
        long = LH.check(long_cfg, long_starts, seed=seed)
        log(LH.line(long))
    if not is_writer():
        return {"summary": summ, "resumed": len(done), "long_horizon": long, "worst": worst, "paths": []}
    paths = [
        write_npz(out / "results.npz", **cols),
        atomic_write(out / "results.csv", SM.to_csv(cols)),
        write_json(out / "summary.json", summ),
        atomic_write(
            out / "summary.md", SM.to_markdown(summ, f"Evaluation: {family}, split {split}, seed {seed}")
        ),
    ]
    from .. import plots  # matplotlib loads when a figure is drawn, not with jaxsmc

    paths += plots.evaluation_figures(cols, summ, out)
    if replays > 0:
        paths.append(_worst_replays(raw, spec, key, cols, out, replays))
    if long is not None:
        paths.append(write_json(out / "long_horizon.json", long))
    return {"summary": summ, "resumed": len(done), "long_horizon": long, "worst": worst, "paths": paths}


def _long_config(cfg, T: float, starts: int):
    """The config of the long-horizon check (None when ``T`` is 0), validated."""
    if T == 0:
        return None
    if not T >= 2 * LH.WINDOW:
        raise ConfigError(f"--long: 0 (none) or at least {2 * LH.WINDOW:g} s, got {T:g}")
    if starts < 1:
        raise ConfigError(f"--long-starts: must be positive, got {starts}")
    return LH.at_horizon(cfg, T)


def _resume(out: Path, manifest: dict, chunk_dir: Path, log) -> dict:
    """The finished chunks (index -> metrics) of the same evaluation in ``out``; a new ``out``
    gets the manifest."""
    done: dict[int, Any] = {}
    if not (out / MANIFEST).exists():
        write_json(out / MANIFEST, manifest)
        return done
    if read_manifest(out) != json.loads(json.dumps(manifest)):
        raise ConfigError(
            f"{out} holds an evaluation of another configuration, scenario set or "
            "chunk size; choose another --out or remove it"
        )
    for f in sorted(chunk_dir.glob("chunk_*.npz")):
        z = np.load(f)
        done[int(f.stem.split("_")[1])] = Metrics(**{k: z[k] for k in Metrics._fields if k in z})
    if done:
        log(f"resuming: {len(done)} chunk(s) already in {chunk_dir}")
    return done


def worst_scenarios(cols: dict, k: int) -> list[tuple[int, str]]:
    """The ``k`` worst scenarios as ``(index, why)``: the failures, earliest first, then the
    largest position RMSE."""
    div = np.asarray(cols["diverged"], bool)
    t = np.where(div, np.asarray(cols["t_div"], float), np.inf)
    order = np.lexsort((-np.asarray(cols["rmse.position"], float), t))[:k]
    rmse = np.asarray(cols["rmse.position"], float)
    why = [f"fails at {t[i]:.2f} s" if div[i] else f"RMSE {rmse[i]:.3g} m" for i in order]
    return [(int(cols["index"][i]), w) for i, w in zip(order, why)]


def _worst_replays(raw, spec, key, cols, out, k):
    """Re-simulate the k worst scenarios (diverged first, then by position RMSE) with trajectories."""
    from .. import plots

    score = np.where(cols["diverged"], np.inf, cols["rmse.position"])
    worst = np.argsort(-score, kind="stable")[:k]
    runs = {
        f"#{int(cols['index'][i])}": experiment.run(raw, S.sample(key, spec, 1, start=int(i))) for i in worst
    }
    return plots.replay_figure(runs, out)
