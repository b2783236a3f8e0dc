"""``jaxsmc bench``: throughput of the full paper closed loop (cascade, three loops each way,
command filter, RK4) in scenario-steps per second, forward and forward + reverse-mode gradient
(of a scalar cost with respect to every controller gain and the command filter's ωn: what a
tuning differentiates, see :func:`jaxsmc.batch.evaluate.make_value_and_grad`), for several batch sizes
and both precisions. Compile time is reported apart; peak memory is XLA's own accounting of the
compiled executable (arguments + outputs + temporaries, all devices).

``tile`` (scenarios rolled out together per device, both modes) and ``segment`` (the gradient's
checkpoint segment, in steps; 0 = the divisor of the step count nearest its square root) trade
time for memory; docs/performance.md has what each costs."""

from __future__ import annotations

import json
import math
import time

import jax
import jax.numpy as jnp
import numpy as np

from ..sim.built import build
from ..sim.config import ConfigError
from ..sim.rollout import segment_length
from . import evaluate as E
from . import families
from . import scenarios as S


def _paper_cost(m):
    return jnp.sum(m.ise, axis=0) + 1e-4 * jnp.sum(m.tv_rate, axis=0)


def _timed(fn, *args, repeats=2):
    best = math.inf
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - t)
    return best


def _peak_bytes(compiled) -> int | None:
    try:
        ma = compiled.memory_analysis()
        return int(ma.argument_size_in_bytes + ma.output_size_in_bytes + ma.temp_size_in_bytes)
    except Exception:  # some backends do not report
        return None


def run(
    raw: dict,
    batches,
    dtypes,
    modes,
    devices,
    repeats=2,
    log=print,
    tile: int | None = None,
    segment: int = 0,
) -> list[dict]:
    """One row per (dtype, batch, mode); each row has rate (scenario-steps/s), run and compile
    seconds, peak bytes, devices, tile and (gradient rows) checkpoint segment used. ``tile`` (both
    modes; default each mode's own: ``evaluate.TILE`` forward, ``evaluate.GRAD_TILE`` gradient)."""
    steps = build(raw, np.float32).sim.n_steps
    if tile is not None and tile < 1:
        raise ConfigError(f"--tile must be positive, got {tile}")
    if segment < 0 or (segment and steps % segment):
        raise ConfigError(
            f"--segment {segment} must be 0 (automatic) or a positive divisor of the "
            f"{steps} steps of the horizon"
        )
    seg = segment or segment_length(steps)
    rows = []
    spec = families.load_spec("paper")
    # restored after: the precision is a process-wide switch
    x64 = bool(jax.dtypes.canonicalize_dtype(np.float64) == np.float64)
    try:
        for dtype in dtypes:
            jax.config.update("jax_enable_x64", dtype == "float64")
            cfg = build(raw, np.float64 if dtype == "float64" else np.float32)
            steps = cfg.sim.n_steps
            for B in batches:
                devs = devices[: max(1, min(len(devices), B))]
                Bp = math.ceil(B / len(devs)) * len(devs)
                sc = S.sample(S.split_key(0, "test"), spec, Bp)
                for mode in modes:
                    own = E.TILE if mode == "forward" else E.GRAD_TILE
                    t_dev = E._tile(Bp // len(devs), own if tile is None else tile)  # per device
                    if mode == "forward":
                        fn = E.make_evaluator(cfg, sc, devs, tile=t_dev)
                    else:
                        fn = E.make_value_and_grad(cfg, sc, devs, _paper_cost, checkpoint=seg, tile=t_dev)
                    args = fn.place(cfg, sc)  # global arrays when the devices span processes
                    t = time.perf_counter()
                    compiled = fn.lower(*args).compile()
                    t_compile = time.perf_counter() - t
                    if fn.multi:  # processes compile apart; one untimed run makes them meet
                        jax.block_until_ready(compiled(*args))
                    t_run = _timed(compiled, *args, repeats=repeats)
                    row = dict(
                        dtype=dtype,
                        batch=Bp,
                        mode=mode,
                        devices=len(devs),
                        steps=steps,
                        run_s=t_run,
                        compile_s=t_compile,
                        rate=Bp * steps / t_run,
                        peak_bytes=_peak_bytes(compiled),
                        tile=t_dev,
                        segment=seg if mode == "grad" else None,
                    )
                    rows.append(row)
                    log(row)
    finally:
        jax.config.update("jax_enable_x64", x64)
    return rows


def table(rows: list[dict]) -> str:
    fwd = {(r["dtype"], r["batch"]): r["run_s"] for r in rows if r["mode"] == "forward"}
    lines = [
        "| dtype | batch | mode | devices | scenario-steps/s | run (s) | compile (s) | "
        "peak memory (MB) | × forward |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        ratio = r["run_s"] / fwd[(r["dtype"], r["batch"])] if (r["dtype"], r["batch"]) in fwd else None
        mem = "n/a" if r["peak_bytes"] is None else f"{r['peak_bytes'] / 2**20:.0f}"
        lines.append(
            f"| {r['dtype']} | {r['batch']} | {r['mode']} | {r['devices']} | "
            f"{r['rate']:.3g} | {r['run_s']:.3f} | {r['compile_s']:.2f} | {mem} | "
            f"{'' if ratio is None else f'{ratio:.2f}'} |"
        )
    return "\n".join(lines)


def to_json(rows) -> str:
    return json.dumps(rows, indent=2)
