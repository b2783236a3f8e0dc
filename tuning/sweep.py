"""A grid of tunings, seeds x chattering weights x airframe presets, one `jaxsmc tune` run per
process, collected into one table and one Pareto figure (tracking versus chattering on held-out
scenarios, each run normalised by its own starting gains = 1).

    python tuning/sweep.py --seeds 0,1 --weights 0.1,0.5,2 --presets paper,crazyflie -j 2
    python tuning/sweep.py --quick                     # a smoke-size grid, a few steps per run

A preset's tuning config is tuning/<preset>.toml when there is one (its own start gains, scenario
family and tuned gains), else tuning/default.toml with `base.preset` set; every run gets the
grid's `scenarios.seed` and `cost.w_chatter` and no gradient-free baseline. Runs go to
runs/sweep/<preset>/seed<S>_w<W>/run; a run whose heldout.json exists is reused, so running the
same command again continues the grid. `-j P` runs P tunings at once, each on
`--devices-per-run` XLA CPU devices (one core each).

Past one machine: each task of a SLURM job array (or of `srun -n N`) takes its share of the grid
with `--shard I/N` (runs I, I+N, ...; default from SLURM_PROCID/SLURM_NTASKS), and one
`--collect-only` afterwards writes the table and the figure from the runs on the shared disk.

Writes runs/sweep/sweep.md, sweep.csv, sweep.json and pareto.png.
"""

from __future__ import annotations

import argparse
import csv
import io
import itertools
import json
import os
import subprocess
import sys
import tomllib
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import _common

from jaxsmc.io import atomic_write, toml_dumps, write_json
from jaxsmc.tuner.config import TuneConfig, validate

TUNED = "tuned (gradient)"


def base_config(preset: str) -> dict:
    """The tuning config a preset's runs start from (see the module docstring), as TOML tables
    with every section and its defaults."""
    own = _common.HERE / f"{preset}.toml"
    tc = tomllib.loads(own.read_text()) if own.exists() else _common.load()
    tc["base"]["preset"] = preset
    return validate(tc).to_dict()


def grid(seeds, weights, presets) -> list[dict]:
    """The runs of the grid, in a fixed order: ``{"preset", "seed", "w_chatter", "name"}``."""
    return [
        {"preset": p, "seed": s, "w_chatter": w, "name": f"{p}/seed{s}_w{w:g}"}
        for p, s, w in itertools.product(presets, seeds, weights)
    ]


def run_config(point: dict, quick: bool) -> TuneConfig:
    """The validated tuning config of one run of the grid."""
    tc = base_config(point["preset"])
    if quick:
        tc = _common.quick(tc)
    tc["scenarios"]["seed"] = point["seed"]
    tc["cost"]["w_chatter"] = point["w_chatter"]
    tc["baseline"]["method"] = "none"
    return validate(tc)


def tune(point: dict, root: Path, quick: bool, devices: int) -> str:
    """Run (or reuse) one tuning; returns a one-line status. Its output goes to its tune.log."""
    where = root / point["name"]
    if (where / "run" / "heldout.json").exists():
        return f"{point['name']}: done before"
    where.mkdir(parents=True, exist_ok=True)
    atomic_write(where / "tune.toml", toml_dumps(run_config(point, quick).to_dict()))
    cmd = [sys.executable, "-m", "jaxsmc.cli", "tune", "--config", str(where / "tune.toml")]
    ck = where / "run" / "checkpoint.npz"
    cmd += ["--resume", str(where / "run")] if ck.exists() else ["--out", str(where / "run")]
    env = {**os.environ, "JAX_NUM_CPU_DEVICES": str(devices)}
    with open(where / "tune.log", "wb") as log:
        code = subprocess.call(cmd, env=env, stdout=log, stderr=subprocess.STDOUT)
    if code:
        tail = (where / "tune.log").read_text(errors="replace").strip().splitlines()[-1:]
        return f"{point['name']}: FAILED ({code}): {tail[0] if tail else ''}"
    return f"{point['name']}: tuned"


def collect(points: list[dict], root: Path) -> list[dict]:
    """One row per finished run: the tuned gains' held-out numbers (start gains = 1)."""
    rows = []
    for p in points:
        f = root / p["name"] / "run" / "heldout.json"
        if not f.exists():
            continue
        t = json.loads(f.read_text())[TUNED]
        rows.append(
            {
                **{k: p[k] for k in ("preset", "seed", "w_chatter")},
                "tracking": t["tracking"]["mean"],
                "tracking_itae": t["tracking_itae"]["mean"],
                "tracking_ise": t["tracking_ise"]["mean"],
                "chatter": t["chatter"]["mean"],
                "failure_rate": t["failure_rate"],
            }
        )
    return rows


def pareto(rows: list[dict]) -> list[bool]:
    """Whether each row is on its preset's front: no other run of the preset has both less (or
    equal) tracking and chattering and one of them strictly less."""

    def valid(r):
        return None not in (r["tracking"], r["chatter"])  # None: every scenario diverged

    def dominated(r):
        return any(
            o is not r
            and valid(o)
            and o["preset"] == r["preset"]
            and o["tracking"] <= r["tracking"]
            and o["chatter"] <= r["chatter"]
            and (o["tracking"] < r["tracking"] or o["chatter"] < r["chatter"])
            for o in rows
        )

    return [valid(r) and not dominated(r) for r in rows]


def markdown(rows: list[dict], front: list[bool], kind: str) -> str:
    f = lambda v: "—" if v is None else f"{v:.3f}"  # noqa: E731
    lines = [
        "Held-out `test` scenarios of each run's own seed, exact controller; every run normalised by "
        f"its own starting gains (= 1.000); the tuning minimised {kind}. * = on its preset's front.",
        "",
        "| preset | seed | w_chatter | tracking | tracking ITAE | tracking ISE | chattering | failure rate |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r, on in zip(rows, front):
        lines.append(
            f"| {r['preset']} | {r['seed']} | {r['w_chatter']:g}{' *' if on else ''} | "
            f"{f(r['tracking'])} | {f(r['tracking_itae'])} | {f(r['tracking_ise'])} | "
            f"{f(r['chatter'])} | {r['failure_rate']:.1%} |"
        )
    return "\n".join(lines) + "\n"


def figure(rows: list[dict], front: list[bool], path: Path, kind: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 4.2))
    for i, preset in enumerate(dict.fromkeys(r["preset"] for r in rows)):
        mine = [(r, on) for r, on in zip(rows, front) if r["preset"] == preset and r["chatter"] is not None]
        color = f"C{i}"
        ax.plot(
            [r["chatter"] for r, _ in mine], [r["tracking"] for r, _ in mine], "o", color=color, alpha=0.5
        )
        edge = sorted((r["chatter"], r["tracking"]) for r, on in mine if on)
        if edge:
            ax.plot(*zip(*edge), "-", color=color, label=preset)
        for r, _ in mine:
            ax.annotate(f"w={r['w_chatter']:g}", (r["chatter"], r["tracking"]), fontsize=7, color=color)
    ax.plot([1.0], [1.0], "k*", ms=10, label="starting gains")
    ax.set_xscale("log")
    ax.set_xlabel("chattering (start = 1, log scale)")
    ax.set_ylabel(f"tracking {kind} (start = 1)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which="both")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return atomic_write(path, buf.getvalue())


def _list(kind):
    return lambda text: [kind(v) for v in text.split(",")]


def _shard(text):
    i, n = (int(v) for v in text.split("/"))
    if not 0 <= i < n:
        raise argparse.ArgumentTypeError(f"--shard {text}: expected I/N with 0 <= I < N")
    return i, n


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=_list(int), default=[0, 1], help="scenario seeds")
    ap.add_argument("--weights", type=_list(float), default=[0.1, 0.5, 2.0], help="chattering weights")
    ap.add_argument("--presets", type=_list(str), default=["paper"], help="airframe presets")
    ap.add_argument("-j", "--jobs", type=int, default=1, help="tunings at once on this machine")
    ap.add_argument("--devices-per-run", type=int, default=1, help="XLA CPU devices of each tuning")
    default_shard = f"{os.environ.get('SLURM_PROCID', 0)}/{os.environ.get('SLURM_NTASKS', 1)}"
    ap.add_argument("--shard", type=_shard, default=_shard(default_shard), help="this task's share, I/N")
    ap.add_argument("--collect-only", action="store_true", help="write the table and figure only")
    ap.add_argument("--quick", action="store_true", help="smoke size: a few steps, short horizons")
    ap.add_argument("--out", type=Path, default=Path("runs/sweep"), help="root of the runs")
    a = ap.parse_args(argv)
    points = grid(a.seeds, a.weights, a.presets)
    if not a.collect_only:
        i, n = a.shard
        mine = points[i::n]
        with ThreadPoolExecutor(max_workers=max(1, a.jobs)) as pool:
            for line in pool.map(lambda p: tune(p, a.out, a.quick, a.devices_per_run), mine):
                print(line, flush=True)
        if n > 1:  # the other tasks' runs are collected by --collect-only
            return 0
    rows = collect(points, a.out)
    if not rows:
        print("no finished runs to collect", file=sys.stderr)
        return 1
    front = pareto(rows)
    kind = run_config(points[0], a.quick).cost.tracking.upper()
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=[*rows[0], "on_front"], lineterminator="\n")
    w.writeheader()
    w.writerows({**r, "on_front": on} for r, on in zip(rows, front))
    md = markdown(rows, front, kind)
    paths = [
        atomic_write(a.out / "sweep.md", md),
        atomic_write(a.out / "sweep.csv", buf.getvalue()),
        write_json(a.out / "sweep.json", [{**r, "on_front": on} for r, on in zip(rows, front)]),
        figure(rows, front, a.out / "pareto.png", kind),
    ]
    print(md)
    print(f"{len(rows)} of {len(points)} runs collected", *(f"wrote {p}" for p in paths), sep="\n")
    return 0 if len(rows) == len(points) else 1


if __name__ == "__main__":
    raise SystemExit(main())
