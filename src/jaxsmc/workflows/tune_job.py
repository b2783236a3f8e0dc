"""The main job, :func:`run_tune`: tune the gains by gradient descent through the closed loop
(:mod:`jaxsmc.tuner`; with ``robust.method = "cmaes"`` by the CMA-ES min-max search of
:mod:`jaxsmc.tuner.robust_es`), run the gradient-free baseline on the same budget, compare the starting,
tuned and baseline gains on held-out scenarios, and write the gains files, the figures and
``report.md``."""

from __future__ import annotations

import contextlib
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ..batch import long_horizon as LH
from ..batch.evaluate import select_devices
from ..distributed import is_writer, share
from ..io import atomic_write, toml_dumps, write_json
from ..sim.config import validate
from ..sim.gains_file import apply_gains_file
from ..tuner import reparam as R
from ..tuner.baselines import run_baseline
from ..tuner.config import TuneConfig, base_raw
from ..tuner.loop import gain_values, train
from ..tuner.report import gains_toml, heldout, heldout_markdown, report_markdown
from ..tuner.robust_es import cmaes_minmax
from ..tuner.run import Run
from . import experiment
from .single import paper_figures


def _with_gains(raw: dict, path: Path) -> dict:
    """``raw`` with the gains of the gains file ``path``, validated."""
    return validate(apply_gains_file(raw, path))


def run_tune(
    tc: TuneConfig,
    out: str | Path,
    *,
    resume: bool = False,
    devices: int | None = None,
    log: Callable[[str], None] = print,
    progress: Callable | None = None,
    status: Callable[[str], None] | None = None,
) -> dict:
    """Tune with the validated tuning config ``tc`` (:func:`jaxsmc.tuner.config.validate`) on the
    first ``devices`` devices (all if None), in the run directory ``out``; ``resume`` continues
    from its checkpoint. Writes ``config.toml``, ``history.csv``, ``checkpoint.npz``,
    ``gains_history.npz``, ``gains.toml`` (best on validation, usable as ``--gains``),
    ``gains_baseline.toml`` (the baseline's), ``heldout.json``, ``report.md``, the loss and gains
    figures and ``before_after/`` (the paper experiment with the starting and the tuned gains).

    ``log`` gets the run's lines (start, resume, rollbacks), ``progress`` each history row and the
    step count (:func:`jaxsmc.tuner.loop.train`), ``status`` the baseline's start. Returns
    ``heldout`` (the table), ``markdown`` (it as text), ``step`` (of the best gains) and
    ``paths``; a run that cannot go on raises :class:`jaxsmc.tuner.config.TuningError`.

    In a run of several processes (:mod:`jaxsmc.distributed`) every process computes its share of
    every gradient and evaluation; process 0 writes ``out``, the others keep their checkpoints in
    a temporary directory (given process 0's checkpoint on ``resume``) and write nothing."""
    devs = select_devices(devices)
    out = Path(out)
    if is_writer():
        atomic_write(out / "config.toml", toml_dumps(tc.to_dict()))
    with _work_dir(out, resume) as work:
        run = Run(tc, devs, log=log)
        steps = tc.optim.steps
        log(
            f"tuning {', '.join(p.name for p in run.params)} of {run.controller} on "
            f"'{tc.scenarios.family}' scenarios, {steps} steps, {len(devs)} device(s)"
        )
        es_minmax = tc.robust.method == "cmaes"
        res = (cmaes_minmax if es_minmax else train)(run, work, resume=resume, progress=progress)
        log(f"selected: the gains of step {res['step']} (validation cost {res['val']['total']:.4g})")
        if res["step"] == 0:
            log("warning: no validated step beat the starting gains; gains.toml holds the start")
        # what the costs are normalised by: the paper's gains, or the preset's / a gains file's
        start = (
            ("paper" if tc.base.preset == "paper" else f"{tc.base.preset} preset")
            if not tc.base.gains
            else "start gains"
        )
        candidates = {start: run.u0, "tuned (CMA-ES min-max)" if es_minmax else "tuned (gradient)": res["u"]}
        budget = steps * run.pad(tc.scenarios.batch)
        es = None
        if tc.baseline.method != "none":
            if status is not None:
                status(f"gradient-free baseline: {tc.baseline.method} with the same {budget} rollouts")
            es = run_baseline(run, budget)
            candidates[es["label"]] = es["u"]
        log(f"held-out evaluation: {len(candidates)} gain sets on {tc.scenarios.test} test scenarios")
        table = heldout(run, candidates)
        md = heldout_markdown(table, tc.scenarios.test, tc.eval.T, tc.cost.tracking)
        long = _long_horizon(run, candidates, tuned=list(candidates)[1], log=log)
        if long:
            md += (
                f"\nLong horizon ({tc.eval.long_T:g} s, {tc.eval.long_starts} rest starts on the "
                "nominal airframe, jaxsmc.batch.long_horizon):\n\n" + LH.markdown(long)
            )
        report = report_markdown(run, res, es, md, start)  # evaluates: on every process
    if not is_writer():
        return {"heldout": table, "markdown": md, "step": res["step"], "paths": []}
    paths = [
        atomic_write(
            out / "gains.toml",
            gains_toml(
                run, None if res["step"] == 0 else res["u"], f"best on validation, step {res['step']}"
            ),
        )
    ]
    if es is not None:
        paths.append(atomic_write(out / "gains_baseline.toml", gains_toml(run, es["u"], es["label"])))
    paths.append(write_json(out / "heldout.json", table))
    if long:
        paths.append(write_json(out / "long_horizon.json", long))
    paths += _figures(run, res, out, start)
    paths.append(atomic_write(out / "report.md", report))
    return {"heldout": table, "markdown": md, "step": res["step"], "paths": paths}


def _long_horizon(run: Run, candidates: dict, tuned: str, log) -> dict:
    """The long-horizon check (``eval.long_T`` s, ``eval.long_starts`` starts; none when 0) of
    every candidate's gains; warns when the tuned gains do not pass it."""
    T, n = run.tc.eval.long_T, run.tc.eval.long_starts
    if not T:
        return {}
    out = {}
    for name, u in candidates.items():
        log(f"long-horizon check of the {name} gains: {n} rest starts over {T:g} s ...")
        cfg = LH.at_horizon(R.apply(run.cfg(run.tc.eval.T), run.params, u), T)
        out[name] = LH.check(cfg, n, seed=run.tc.scenarios.seed)
        log("  " + LH.line(out[name]))
    if not out[tuned]["ok"]:
        log(f"warning: the tuned gains do not pass the {T:g} s long-horizon check")
    return out


def _checkpoint_bytes(out: Path, resume: bool) -> bytes | None:
    ck = out / "checkpoint.npz"
    return ck.read_bytes() if resume and ck.exists() else None


@contextlib.contextmanager
def _work_dir(out: Path, resume: bool):
    """Where the tuning loop keeps its checkpoint and history: ``out`` on process 0; on the other
    processes of a distributed run a temporary directory, removed after, that starts with process
    0's checkpoint when resuming (so every process resumes at the same step)."""
    ck = share(lambda: _checkpoint_bytes(out, resume))
    if is_writer():
        yield out
        return
    with tempfile.TemporaryDirectory(prefix="jaxsmc-tune-") as tmp:
        if ck is not None:
            (Path(tmp) / "checkpoint.npz").write_bytes(ck)
        yield Path(tmp)


def _figures(run: Run, res: dict, out: Path, start: str) -> list[Path]:
    """The loss and gains over the steps, and the paper experiment before and after
    (``before_after/``)."""
    from .. import plots  # matplotlib loads when a figure is drawn, not with jaxsmc

    z = np.load(out / "gains_history.npz")
    switches = tuple(int(step) for step, _ in run.tc.optim.horizons[1:])
    paths = plots.tuning_figures(
        res["history"],
        {k: z[k] for k in z.files},
        gain_values(run.u0, run.params),
        out,
        selected=res["step"],
        switches=switches,
    )
    raw = base_raw(run.tc, run.tc.eval.T)
    before = experiment.run(raw)
    after = experiment.run(_with_gains(raw, out / "gains.toml"))
    return paths + paper_figures(
        {"paper gains" if start == "paper" else start: before, "tuned gains": after}, out / "before_after"
    )
