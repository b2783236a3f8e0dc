"""Helpers shared by the tuning scripts: load a tuning config, shrink it for --quick, run it."""

from __future__ import annotations

import copy
import subprocess
import sys
import tomllib
from pathlib import Path

HERE = Path(__file__).parent


def load(name: str = "default.toml") -> dict:
    return tomllib.loads((HERE / name).read_text())


def quick(tc: dict) -> dict:
    tc = copy.deepcopy(tc)
    tc["optim"].update(steps=4, val_every=2, checkpoint_every=2, horizons=[[0, 0.5]], warmup=1)
    tc["scenarios"].update(batch=4, val=8, test=16)
    tc["eval"] = {"T": 2.0}
    tc["cost"]["chatter_from"] = min(tc["cost"].get("chatter_from", 0.0), 0.25)
    tc["baseline"].update(popsize=4, batch=2)
    return tc


def compare_size(tc: dict, steps: int, batch: int = 16, quick: bool = False, horizon: float = 2.0) -> dict:
    """The size of the comparison scripts: ``steps`` steps of ``batch`` training scenarios of
    ``horizon`` seconds, validation every 5 steps on 32 scenarios and 64 held out, both at 5 s;
    ``quick``: a toy size for CI (4 steps of 4 scenarios at 0.3 s, 4 scenarios at 0.5 s)."""
    tc = copy.deepcopy(tc)
    tc["optim"].update(steps=steps, val_every=5, checkpoint_every=5, horizons=[[0, horizon]], warmup=2)
    tc["scenarios"].update(batch=batch, val=32, test=64)
    tc["eval"] = {"T": 5.0}
    if quick:
        tc["optim"].update(steps=4, val_every=2, checkpoint_every=2, horizons=[[0, 0.3]], warmup=1)
        tc["scenarios"].update(batch=4, val=4, test=4)
        tc["eval"] = {"T": 0.5}
        tc["cost"]["chatter_from"] = 0.05
    return tc


def start_jax():
    """JAX with one XLA CPU device per core (set before its backends start); returns ``jax``."""
    import jax

    from jaxsmc.batch.evaluate import configure_cpu_devices

    try:
        configure_cpu_devices()
    except RuntimeError:
        pass
    return jax


class TuneFailed(RuntimeError):
    """``jaxsmc tune`` stopped; the message is its last line (why)."""


def tune(tc: dict, out: Path) -> Path:
    """Write ``tc`` to ``out/tune.toml`` and run ``jaxsmc tune`` on it; returns ``out/run``.
    Its output is passed through; if it fails, :class:`TuneFailed` carries its last line."""
    from jaxsmc.io import toml_dumps

    out.mkdir(parents=True, exist_ok=True)
    cfg = out / "tune.toml"
    cfg.write_text(toml_dumps(tc))
    p = subprocess.Popen(
        [sys.executable, "-m", "jaxsmc.cli", "tune", "--config", str(cfg), "--out", str(out / "run")],
        stderr=subprocess.PIPE,
    )
    tail = b""
    for chunk in iter(lambda: p.stderr.read1(4096), b""):
        sys.stderr.buffer.write(chunk)
        sys.stderr.flush()
        tail = (tail + chunk)[-4096:]
    if p.wait() != 0:
        lines = [ln for ln in tail.decode(errors="replace").replace("\r", "\n").splitlines() if ln.strip()]
        raise TuneFailed(lines[-1] if lines else f"jaxsmc tune exited with {p.returncode}")
    return out / "run"
