"""Writing results: every file goes to a temporary name in its directory and is renamed into
place, so an interrupted or failed command never leaves a half-written file."""

from __future__ import annotations

import io as _io
import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any

import jax
import numpy as np

from .sim.metrics import ERROR_CHANNELS, INPUT_CHANNELS, Metrics


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write(path: str | Path, data: bytes | str) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        # mkstemp makes the file 0600; the result gets what a plain open() would (0666 less umask)
        os.fchmod(fd, 0o666 & ~_umask())
        with os.fdopen(fd, "wb") as fh:
            fh.write(data.encode() if isinstance(data, str) else data)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def _clean(v):
    """JSON-safe value: non-finite floats become ``None``."""
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    if isinstance(v, (np.floating, float)):
        return float(v) if math.isfinite(v) else None
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.bool_):
        return bool(v)
    if isinstance(v, np.ndarray):
        return _clean(v.tolist())
    return v


def write_json(path, obj) -> Path:
    return atomic_write(path, json.dumps(_clean(obj), indent=2, allow_nan=False) + "\n")


def write_npz(path, **arrays) -> Path:
    buf = _io.BytesIO()
    named: dict[str, Any] = {k: np.asarray(v) for k, v in arrays.items()}
    np.savez(buf, **named)
    return atomic_write(path, buf.getvalue())


def metrics_dict(m: Metrics) -> dict:
    """Metrics of one rollout as nested dicts keyed by channel name (JSON-ready)."""
    m = jax.tree.map(np.asarray, m)
    per_error = {
        ch: {
            "rmse": m.rmse[i],
            "ise": m.ise[i],
            "iae": m.iae[i],
            "itae": m.itae[i],
            "peak": m.peak_e[i],
            "converged": m.converged[i],
            "conv_time": m.conv_time[i] if m.converged[i] else None,
            **({} if m.zeta1_end is None else {"zeta1_end": m.zeta1_end[i]}),
        }
        for i, ch in enumerate(ERROR_CHANNELS)
    }
    per_input = {
        ch: {
            "tv_rate": m.tv_rate[j],
            "tv_head": m.tv_head[j],
            "hf_share": m.hf_share[j],
            "effort": m.effort[j],
            "peak": m.peak_U[j],
        }
        for j, ch in enumerate(INPUT_CHANNELS)
    }
    return {
        "diverged": bool(m.diverged),
        "t_div": float(m.t_div) if m.diverged else None,
        "errors": per_error,
        "inputs": per_input,
        "sat_share": float(m.sat_share[0]),
    }


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple, np.ndarray)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    return repr(float(v))


def toml_dumps(raw: dict) -> str:
    """Write a dict of sections (tables of scalars, strings, arrays and sub-tables) as TOML: the
    subset jaxsmc's configs use."""
    out = []

    def table(name, t):
        out.append(f"[{name}]")
        out.extend(f"{k} = {_toml_value(v)}" for k, v in t.items() if not isinstance(v, dict))
        out.append("")
        for k, v in t.items():
            if isinstance(v, dict):
                table(f"{name}.{k}", v)

    for section, t in raw.items():
        table(section, t)
    return "\n".join(out)
