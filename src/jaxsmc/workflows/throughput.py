"""Throughput of the paper closed loop, :func:`run_bench`: scenario-steps per second forward and
with the reverse-mode gradient, per batch size and precision (:mod:`jaxsmc.batch.bench`)."""

from __future__ import annotations

from collections.abc import Callable

from ..batch import bench
from ..batch.evaluate import GRAD_TILE, TILE, select_devices


def run_bench(
    raw: dict,
    batches,
    dtypes,
    modes,
    *,
    devices: int | None = None,
    repeats: int = 2,
    tile: int | None = None,
    segment: int = 0,
    log: Callable[[dict], None] = lambda row: None,
) -> dict:
    """Time the validated config ``raw`` on batches of paper-family scenarios, every
    (dtype, batch, mode), on the first ``devices`` devices (all if None), best of ``repeats``,
    ``tile`` scenarios per device at most (default each mode's own), gradient checkpoint segments
    of ``segment`` steps (0: automatic). ``log`` gets each row as it is measured. Returns ``rows``,
    and the ``title``, ``table`` (markdown) and ``json`` texts of them."""
    devs = select_devices(devices)
    rows = bench.run(raw, batches, dtypes, modes, devs, repeats=repeats, log=log, tile=tile, segment=segment)
    T, surf = raw["sim"]["T"], raw["controller"].get("surface") or raw["controller"]["kind"]
    seg = next((r["segment"] for r in rows if r["segment"] is not None), None)
    title = (
        f"paper closed loop ({surf}, RK4, dt {raw['sim']['dt']:g} s, horizon {T:g} s), "
        f"{devs[0].platform} x{len(devs)}, tiles of at most "
        + (f"{TILE} (forward) and {GRAD_TILE} (gradient)" if tile is None else f"{tile}")
        + " per device"
        + ("" if seg is None else f", gradient checkpoint segments of {seg} steps")
    )
    return {"rows": rows, "title": title, "table": bench.table(rows), "json": bench.to_json(rows)}
