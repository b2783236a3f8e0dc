"""The airframes' table: the paper's controller and gains, the rescaled start, the tuned sliding-mode
gains with and without anti-windup, and the tuned cascaded PID, on the same held-out scenarios.

Every row is the exact controller on `--n` scenarios of the `test` split of the 'rest' family (starts at
rest, position offsets up to 1 m per axis times the airframe's [scale] length, mixed disturbances and
model mismatch), horizon `--T`. Columns: failure rate (divergence or a tumble past termination.tilt_bound),
position ITAE (sum over x, y, z, m s^2) and RMSE (m), mean and p95; chattering (total variation rate of
the roll and pitch torques, N m/s); share of samples with the rotors saturated.

    python tuning/airframes.py --preset paper-rotors --tuned runs/tune-paper-rotors/gains.toml \\
        --pid runs/tune-pid-paper-rotors/gains.toml --out docs/airframes_paper-rotors.md
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from jaxsmc.batch import evaluate as E

START = Path(__file__).parent / "gains"


def rows(preset: str, tuned: str, pid: str | None) -> list[tuple[str, list, str | None]]:
    """(label, overrides, gains file) of each row."""
    paper = str(START / "paper.toml")
    start = str(START / f"{preset}-start.toml")
    out = [
        (
            "paper laws and gains (no limits, no anti-windup)",
            ["controller.limits=false", "controller.anti_windup=off"],
            paper,
        ),
        ("paper gains, limits, anti-windup off", ["controller.anti_windup=off"], paper),
        ("paper gains, limits, conditioned anti-windup", [], paper),
        ("start: paper gains rescaled (conditioned)", [], start),
        ("tuned, anti-windup off", ["controller.anti_windup=off"], tuned),
        ("tuned, back-calculation", ["controller.anti_windup=backcalc"], tuned),
        ("tuned, conditioned anti-windup", [], tuned),
    ]
    if pid:
        out.append(
            (
                "cascaded PID, limits, tuned the same way",
                ["controller.kind=pid", "controller.limits=true"],
                pid,
            )
        )
    return out


def measure(preset: str, over: list, gains: str | None, n: int, T: float, seed: int) -> dict:
    import jaxsmc
    from jaxsmc.batch import families
    from jaxsmc.sim import config as C
    from jaxsmc.sim.files import read_preset
    from jaxsmc.sim.gains_file import apply_gains_file

    # the overrides first (a controller.kind resets the gains), then the gains file
    raw = C.apply_overrides(read_preset(preset), [f"sim.T={T}", *over])
    raw = C.validate(apply_gains_file(raw, gains) if gains else raw)
    _, m = E.evaluate(jaxsmc.build(raw), families.load_spec("rest"), n=n, seed=seed, split="test")
    ok = ~np.asarray(m.diverged)
    itae = np.asarray(m.itae)[:3].sum(0)[ok]
    rmse = np.sqrt((np.asarray(m.rmse)[:3] ** 2).sum(0))[ok]
    tv = np.asarray(m.tv_rate)[1:3].sum(0)[ok]
    stat = lambda v: (float(np.mean(v)), float(np.percentile(v, 95))) if v.size else (np.nan, np.nan)  # noqa: E731
    return {
        "failure": float(1 - ok.mean()),
        "itae": stat(itae),
        "rmse": stat(rmse),
        "chatter": stat(tv),
        "sat": float(np.asarray(m.sat_share)[0][ok].mean()) if ok.any() else np.nan,
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", required=True)
    ap.add_argument("--tuned", required=True, help="gains.toml of the sliding-mode tuning run")
    ap.add_argument("--pid", default=None, help="gains.toml of the PID tuning run")
    ap.add_argument("--n", type=int, default=1024)
    ap.add_argument("--T", type=float, default=10.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=None, help="Markdown file, rewritten after every row")
    ap.add_argument("--only", default=None, help="rows whose label contains this text")
    args = ap.parse_args()
    E.configure_cpu_devices()
    lines = [
        f"`{args.preset}`: {args.n} held-out `rest` scenarios (test split, seed {args.seed}), {args.T:g} s, "
        "exact controller (`python tuning/airframes.py`, see its docstring).",
        "",
        "| controller and gains | failure rate | position ITAE mean (p95) | position RMSE mean (p95), m "
        "| chattering U2+U3 mean (p95), N m/s | rotors saturated |",
        "|---|---|---|---|---|---|",
    ]
    for label, over, gains in rows(args.preset, args.tuned, args.pid):
        if args.only and args.only not in label:
            continue
        r = measure(args.preset, over, gains, args.n, args.T, args.seed)
        f = lambda p: f"{p[0]:.3g} ({p[1]:.3g})"  # noqa: E731
        line = (
            f"| {label} | {r['failure']:.1%} | {f(r['itae'])} | {f(r['rmse'])} | {f(r['chatter'])} "
            f"| {r['sat']:.1%} |"
        )
        print(line, flush=True)
        lines.append(line)
        if args.out:
            Path(args.out).write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
