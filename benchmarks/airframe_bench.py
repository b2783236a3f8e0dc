"""Throughput of an airframe preset against the `paper` preset, interleaved in one process.

The airframe presets run their controller at 500 Hz with the plant sub-stepped at 1 kHz, the paper at
1 kHz for both, so the figure compared is simulated scenario-seconds per second (batch x horizon / run
time), not scenario-steps. Each round times both presets' forward pass and gradient (jaxsmc.batch.bench,
the paper family's scenarios); the medians over rounds and their ratio are printed.

    python benchmarks/airframe_bench.py --preset paper-rotors --batch 4096 --rounds 3
"""

from __future__ import annotations

import argparse
import statistics

from jaxsmc.batch import bench
from jaxsmc.batch import evaluate as E


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="paper-rotors")
    ap.add_argument("--batch", type=int, default=4096)
    ap.add_argument("--horizon", type=float, default=2.0)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    E.configure_cpu_devices()
    import jax

    import jaxsmc

    devices = jax.devices()
    presets = ("paper", args.preset)
    rate = {(p, m): [] for p in presets for m in ("forward", "grad")}
    for r in range(args.rounds):
        for p in presets if r % 2 == 0 else presets[::-1]:
            raw = jaxsmc.load(p, overrides=[f"sim.T={args.horizon}"])
            rows = bench.run(raw, [args.batch], ["float32"], ["forward", "grad"], devices, log=lambda _: None)
            for row in rows:
                rate[(p, row["mode"])].append(row["batch"] * args.horizon / row["run_s"])
    med = {k: statistics.median(v) for k, v in rate.items()}
    print(f"batch {args.batch}, float32, {args.horizon:g} s, {len(devices)} device(s), {args.rounds} rounds")
    print("| preset | forward (scenario-s/s) | gradient (scenario-s/s) | gradient / forward time |")
    print("|---|---|---|---|")
    for p in presets:
        f, g = med[(p, "forward")], med[(p, "grad")]
        print(f"| {p} | {f:.4g} | {g:.4g} | {f / g:.2f} |")
    ratio = med[(args.preset, "forward")] / med[("paper", "forward")]
    print(f"forward ratio {args.preset} / paper: {ratio:.2f}")


if __name__ == "__main__":
    main()
