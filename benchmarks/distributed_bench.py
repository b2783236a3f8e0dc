"""Two processes of one device against one process of two devices: ``jaxsmc bench`` on the same
mesh size, run either as one process over ``--devices`` XLA CPU devices (*one*) or as that many
processes of one device each joined by ``jax.distributed`` (*multi*, ``jaxsmc launch -n``).

The two sides run as ``--pairs`` interleaved pairs (one multi, multi one, ...), as in
``ab_bench.py``, since this host's speed swings between processes a minute apart; the table gives
each side's run times, multi/one of the medians and each pair's ratio (run time: above 1 is slower;
the throughput ratio is its inverse), and the load average before and after. Both sides share
the persistent XLA compilation cache; compile time is not part of the run time.

    python benchmarks/distributed_bench.py                      # 4096 float32, both modes, 3 pairs
    python benchmarks/distributed_bench.py --pairs 5 --batches 1024,4096 --modes forward
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

import ab_bench  # the pair comparison and its table

JAXSMC = [sys.executable, "-m", "jaxsmc.cli"]


def bench(side: str, args) -> dict:
    """One ``jaxsmc bench --json`` run of ``side``: run seconds per (dtype, batch, mode)."""
    cmd = ["bench", "--batches", args.batches, "--dtypes", args.dtypes, "--modes", args.modes]
    cmd += ["--repeats", str(args.repeats), "--horizon", str(args.horizon), "--json"]
    n = str(args.devices)
    if side == "one":
        cmd = [*JAXSMC, *cmd, "--devices", n]
        env = {**os.environ, "JAX_NUM_CPU_DEVICES": n}
    else:
        cmd = [*JAXSMC, "launch", "-n", n, "--", *cmd]
        env = dict(os.environ)
    p = subprocess.run(cmd, env=env, capture_output=True, text=True)
    if p.returncode:
        raise SystemExit(f"distributed_bench: the {side} side failed ({p.returncode}):\n{p.stderr[-3000:]}")
    # the launcher prefixes process i's lines with [i]; process 0 prints the rows
    lines = [ln.removeprefix("[0] ") for ln in p.stdout.splitlines() if not ln.startswith("[1")]
    start, end = lines.index("["), len(lines) - lines[::-1].index("]")  # bench --json: an indented list
    rows = json.loads("\n".join(lines[start:end]))
    if {r["devices"] for r in rows} != {args.devices}:
        raise SystemExit(f"distributed_bench: the {side} side ran on {rows[0]['devices']} device(s)")
    return {(r["dtype"], r["batch"], r["mode"]): r["run_s"] for r in rows}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--pairs", type=int, default=3)
    ap.add_argument("--devices", type=int, default=2, help="mesh size: devices of one, processes of multi")
    ap.add_argument("--batches", default="4096")
    ap.add_argument("--dtypes", default="float32")
    ap.add_argument("--modes", default="forward,grad")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--horizon", type=float, default=2.0)
    args = ap.parse_args(argv)
    times = {"base": {}, "head": {}}  # ab_bench's names: base = one process, head = multi
    load0 = os.getloadavg()
    for i in range(args.pairs):
        for side in ("multi", "one") if i % 2 == 0 else ("one", "multi"):
            for case, t in bench(side, args).items():
                times["base" if side == "one" else "head"].setdefault(case, []).append(t)
            print(f"pair {i + 1}/{args.pairs}: {side} done", file=sys.stderr, flush=True)
    load1 = os.getloadavg()
    print(
        f"{args.devices} processes x 1 device (multi) against 1 process x {args.devices} devices (one), "
        f"jaxsmc bench --horizon {args.horizon:g} --repeats {args.repeats}, {args.pairs} interleaved pairs; "
        f"load average {load0[0]:.2f} before, {load1[0]:.2f} after"
    )
    text = ab_bench.table(ab_bench.compare(times))
    for old, new in (("head/base", "multi/one"), ("base", "one"), ("head", "multi")):
        text = text.replace(old, new)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
