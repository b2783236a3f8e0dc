"""Where the time of a checkpointed gradient goes, by phase and by source function.

Compiles the forward evaluator and the gradient of ``jaxsmc bench`` (paper closed loop, paper
family, cost ISE + 1e-4 x chattering index, with respect to the gains and the command filter's
wn) on ONE device, times both, then runs each once under ``jax.profiler`` and sorts the kernels:

* by phase: the first forward pass (which keeps the segment-start carries), the re-run of each
  segment in the backward pass (which stores that segment's intermediates), the backward steps,
  and loop bookkeeping (copies of loop carries, kernels with no source);
* by the source function whose operation is the root of the kernel.

Profiled kernel times include the profiler's own cost per kernel, so read shares, not seconds.

    python benchmarks/gradient_profile.py [--preset paper] [--batch 512] [--horizon 0.4] [--top 15]
"""

from __future__ import annotations

import argparse
import collections
import glob
import gzip
import json
import re
import sys
import tempfile
import time

import jax
import numpy as np

from jaxsmc.batch import evaluate as E
from jaxsmc.batch import families
from jaxsmc.batch import scenarios as S
from jaxsmc.batch.bench import _paper_cost
from jaxsmc.sim.built import build
from jaxsmc.sim.config import load


def best(fn, *args, repeats=3):
    jax.block_until_ready(fn(*args))
    t = float("inf")
    for _ in range(repeats):
        s = time.perf_counter()
        jax.block_until_ready(fn(*args))
        t = min(t, time.perf_counter() - s)
    return t


def kernel_times(fn, *args) -> dict[str, list]:
    """Kernel name -> [calls, profiled microseconds] for one run of ``fn``. A kernel that XLA
    splits over the thread pool also logs an ``end: NAME`` part; its time counts for NAME."""
    jax.block_until_ready(fn(*args))
    with tempfile.TemporaryDirectory() as d:
        with jax.profiler.trace(d):
            jax.block_until_ready(fn(*args))
        with gzip.open(glob.glob(f"{d}/**/*.trace.json.gz", recursive=True)[0]) as f:
            events = json.load(f)
    events = events["traceEvents"] if isinstance(events, dict) else events
    out = collections.defaultdict(lambda: [0, 0.0])
    for e in events:
        name = e.get("name", "")
        if e.get("ph") != "X" or name.startswith(("$", "ThreadpoolListener")) or "ThunkExecutor" in name:
            continue
        part = name.startswith("end: ")
        row = out[name.removeprefix("end: ")]
        row[0] += 0 if part else 1
        row[1] += e.get("dur", 0)
    return out


def source_table(hlo: str):
    """Instruction name -> (phase, 'file:function') from the HLO's metadata."""
    sec, files, funcs, locs, frames, where = None, {}, {}, {}, {}, {}
    for line in hlo.split("\n"):
        if line in ("FileNames", "FunctionNames", "FileLocations", "StackFrames"):
            sec = line
            continue
        m = re.match(r"^(\d+) (.*)$", line)
        if sec and m:
            i, rest = int(m.group(1)), m.group(2)
            ids = {k: int(v) for k, v in re.findall(r"(\w+)=(\d+)", rest)}
            if sec == "FileNames":
                files[i] = rest.strip('"').rsplit("/", 1)[-1]
            elif sec == "FunctionNames":
                funcs[i] = rest.strip('"').rsplit(".", 1)[-1]
            elif sec == "FileLocations":
                locs[i] = f"{files[ids['file_name_id']]}:{funcs[ids['function_name_id']]}"
            else:
                frames[i] = ids["file_location_id"]
            continue
        sec = None if not m else sec
        m = re.match(r"\s*(?:ROOT )?%(\S+) = .*?op_name=\"([^\"]*)\"(?:.*stack_frame_id=(\d+))?", line)
        if m:
            name, op, frame = m.group(1), m.group(2), m.group(3)
            phase = (
                "segment re-run"
                if "rematted_computation" in op
                else "backward"
                if "transpose(" in op
                else "first forward"
            )
            where[name] = (phase, locs.get(frames.get(int(frame or -1)), "?"))
    return where


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--preset", default="paper", help="preset or airframe (its own controller and plant)")
    p.add_argument("--batch", type=int, default=512, help="scenarios (one tile, one device)")
    p.add_argument("--horizon", type=float, default=0.4, help="simulated seconds")
    p.add_argument("--top", type=int, default=15, help="source functions listed")
    a = p.parse_args(argv)
    cfg = build(load(a.preset, overrides=[f"sim.T={a.horizon}"]), np.float32)
    sc = S.sample(S.split_key(0, "test"), families.load_spec("paper"), a.batch)
    dev = jax.devices()[:1]
    fwd = E.make_evaluator(cfg, sc, dev).lower(cfg, sc).compile()
    grad = E.make_value_and_grad(cfg, sc, dev, _paper_cost).lower(cfg, sc).compile()
    tf, tg = best(fwd, cfg, sc), best(grad, cfg, sc)
    n = cfg.sim.n_steps
    print(f"{a.preset} closed loop, {a.batch} scenarios x {n} steps, float32, 1 {dev[0].platform} device")
    print(f"forward {tf:.3f} s, gradient {tg:.3f} s: {tg / tf:.2f}x")
    for label, fn in (("forward", fwd), ("gradient", grad)):
        where = source_table(fn.as_text()) if label == "gradient" else {}
        times = kernel_times(fn, cfg, sc)
        total = sum(v[1] for v in times.values())
        calls = sum(v[0] for v in times.values())
        print(f"\n{label}: {calls / n:.0f} kernels a step")
        if label == "forward":
            continue
        by_phase, by_src = collections.Counter(), collections.Counter()
        phase_calls = collections.Counter()
        for k, (c, us) in times.items():
            phase, src = where.get(k, ("loop bookkeeping", "?"))
            by_phase[phase] += us
            phase_calls[phase] += c
            by_src[(phase, src)] += us
        for phase, us in by_phase.most_common():
            print(f"  {phase:18s} {phase_calls[phase] / n:6.0f} kernels a step {100 * us / total:5.1f} %")
        print(f"\n  top {a.top} (phase, source of the kernel's root operation) by profiled share:")
        for (phase, src), us in by_src.most_common(a.top):
            print(f"  {phase:18s} {src:45s} {100 * us / total:5.1f} %")
    return 0


if __name__ == "__main__":
    sys.exit(main())
