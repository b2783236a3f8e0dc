"""Controllers compared on the same scenarios (``jaxsmc compare --controllers ... --scenarios N``).

Each controller is ``NAME[:GAINS]``: a sliding surface of the config's cascade (``itsmc``,
``lsmc``, ``tsmc``, or a registered one; an anti-windup it cannot use is swapped and said) or a
controller kind (``pid``: on an airframe preset its packaged settings and gains,
``presets/controllers``), with an optional gains file. Every controller is evaluated on the same
``N`` scenarios (one split, one seed) by :func:`~jaxsmc.workflows.batch_eval.run_evaluate`, each
into ``DIR/<label>/`` (replayable with ``jaxsmc replay DIR/<label> --scenario I``), and the joint
table holds per controller: failures, position RMSE (median, 95th percentile), position ITAE
(mean), chattering (U2 + U3 total variation per second, mean), effort of U1 (mean), the share of
samples with the rotors saturated (mean), and the worst scenario (the earliest failure, else the
largest position ITAE).
"""

from __future__ import annotations

import csv
import io
import re
from collections.abc import Callable
from pathlib import Path

import numpy as np

from .. import registry
from ..io import atomic_write, write_json
from ..sim.config import ConfigError, load
from . import experiment
from .batch_eval import run_evaluate


def parse_controllers(text: str) -> list[tuple[str, str | None]]:
    """``"itsmc:g.toml,pid"`` -> ``[("itsmc", "g.toml"), ("pid", None)]``; names checked."""
    out = []
    for item in (t.strip() for t in text.split(",")):
        if not item:
            continue
        name, _, gains = item.partition(":")
        name = name.strip()
        if name not in registry.SURFACES and name not in registry.CONTROLLERS:
            known = sorted({*registry.SURFACES, *registry.CONTROLLERS})
            raise ConfigError(
                f"--controllers: unknown controller or surface {name!r}; known: {', '.join(known)}"
            )
        out.append((name, gains.strip() or None))
    if not out:
        raise ConfigError("--controllers: give at least one, e.g. itsmc,pid")
    return out


def resolve(preset: str, config: str | None, overrides: list, items: list, log=print) -> dict:
    """The validated config of each controller (label -> raw), all checked before any run."""
    raws = {}
    base = None  # the config as given, read once when a surface is named
    for name, gains in items:
        over = list(overrides)
        if name in registry.CONTROLLERS:
            over.append(f"controller.kind={name}")
        else:
            base = base or load(preset, file=config, overrides=overrides)
            if "surface" not in base["controller"]:
                raise ConfigError(f"--controllers {name}: the config's controller has no sliding surface")
            over.append(f"controller.surface={name}")
            if base["controller"].get("anti_windup") == "conditioned" and name != "itsmc":
                over.append("controller.anti_windup=backcalc")
                log(f"note: {name}: anti_windup 'backcalc' (the preset's 'conditioned' needs the integral)")
        raw = load(preset, file=config, overrides=over, gains_file=gains)
        label = experiment.controller_label(raw) + (f" ({Path(gains).stem})" if gains else "")
        if label in raws:
            raise ConfigError(f"--controllers: {label!r} given twice")
        raws[label] = raw
    return raws


def _slug(label: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", label).strip("_").lower()


def row(cols: dict) -> dict:
    """The joint table's row of one evaluation's per-scenario columns."""
    div = np.asarray(cols["diverged"], bool)
    ok = ~div
    rmse = np.sqrt(sum(np.asarray(cols[f"rmse.{c}"]) ** 2 for c in "xyz"))
    itae: np.ndarray = sum(np.asarray(cols[f"itae.{c}"]) for c in "xyz")  # type: ignore[assignment]
    chat = np.asarray(cols["tv_rate.U2"]) + np.asarray(cols["tv_rate.U3"])
    mean = lambda v: float(np.mean(v[ok])) if ok.any() else None  # noqa: E731
    pct = lambda v, q: float(np.percentile(v[ok], q)) if ok.any() else None  # noqa: E731
    if div.any():
        t = np.where(div, np.asarray(cols["t_div"], float), np.inf)
        w = int(np.argmin(t))
        worst = {"index": int(cols["index"][w]), "why": f"fails at {float(t[w]):.2f} s"}
    else:
        w = int(np.argmax(itae))
        worst = {"index": int(cols["index"][w]), "why": f"ITAE {float(itae[w]):.3g}"}
    sat = cols.get("sat_share")
    return {
        "n": int(div.size),
        "failures": int(div.sum()),
        "rmse_p50": pct(rmse, 50),
        "rmse_p95": pct(rmse, 95),
        "itae": mean(itae),
        "chatter": mean(chat),
        "effort_U1": mean(np.asarray(cols["effort.U1"])),
        "saturated": None if sat is None else mean(np.asarray(sat)),
        "worst": worst,
    }


def _cell(v, fmt="{:.3g}"):
    return "-" if v is None else fmt.format(v)


def markdown(rows: dict, title: str) -> str:
    lines = [
        title,
        "",
        "| controller | failures | position RMSE p50, p95 (m) | ITAE (m s^2) | chattering U2+U3 (N m/s) "
        "| effort U1 | saturated | worst scenario |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for label, r in rows.items():
        lines.append(
            f"| {label} | {r['failures']}/{r['n']} | {_cell(r['rmse_p50'])}, {_cell(r['rmse_p95'])} | "
            f"{_cell(r['itae'])} | {_cell(r['chatter'])} | {_cell(r['effort_U1'])} | "
            f"{_cell(r['saturated'], '{:.1%}')} | {r['worst']['index']} ({r['worst']['why']}) |"
        )
    return "\n".join(lines) + "\n"


def run_compare_set(
    raws: dict,
    out: str | Path,
    *,
    scenarios: int,
    family: str,
    split: str = "test",
    seed: int = 0,
    devices: int | None = None,
    figures: bool = True,
    log: Callable[[str], None] = print,
    progress: Callable | None = None,
) -> dict:
    """Evaluate each controller of ``raws`` (label -> validated config) on the same scenarios;
    writes ``DIR/<label>/`` (each evaluation), ``table.md``, ``table.csv``, ``compare.json`` and
    ``fig_compare_rmse.png``. Returns ``rows``, ``table`` and ``paths``."""
    out = Path(out)
    rows, cols_of, paths = {}, {}, []
    for label, raw in raws.items():
        log(f"{label}: evaluating {scenarios} '{family}' scenarios ...")
        res = run_evaluate(
            raw,
            out / _slug(label),
            scenarios=scenarios,
            family=family,
            split=split,
            seed=seed,
            devices=devices,
            replays=0,
            log=lambda s: None,
            progress=progress,
        )
        cols = dict(np.load(out / _slug(label) / "results.npz"))
        rows[label], cols_of[label] = row(cols), cols
        paths += res["paths"]
    title = f"Controllers on the same {scenarios} '{family}' scenarios (split {split}, seed {seed})"
    table = markdown(rows, title)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    keys = ["n", "failures", "rmse_p50", "rmse_p95", "itae", "chatter", "effort_U1", "saturated"]
    w.writerow(["controller", *keys, "worst_index", "worst"])
    for label, r in rows.items():
        w.writerow([label, *[r[k] for k in keys], r["worst"]["index"], r["worst"]["why"]])
    paths += [
        atomic_write(out / "table.md", table),
        atomic_write(out / "table.csv", buf.getvalue()),
        write_json(out / "compare.json", {"family": family, "split": split, "seed": seed, "rows": rows}),
    ]
    if figures:
        from .. import plots

        paths.append(plots.compare_rmse_figure(cols_of, out))
    for label, r in rows.items():
        log(f"worst of {label}: jaxsmc replay {out / _slug(label)} --scenario {r['worst']['index']}")
    return {"rows": rows, "table": table, "paths": paths}
