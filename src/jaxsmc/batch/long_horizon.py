r"""The long-horizon check: do the adaptive gains stay bounded and the chattering steady past the
evaluation horizon?

:func:`check` flies ``starts`` starts at rest (position offsets up to the config's ``[scale]
length`` per axis, the ``rest`` family) under the paper's sine disturbance of amplitude 1 at the
config's frequency, on the config's own airframe, for the config's horizon ``T`` (60 s or more is
the point), and measures per start

* the failures (divergence or tumble) and their times;
* :math:`\max_i \zeta_{1,i}` over the six channels at 10 s and at the end (a controller without
  adaptive gains has none);
* the chattering :math:`c_w = \frac1w\sum_{k \in w} |U_{2,k+1} - U_{2,k}| + |U_{3,k+1} - U_{3,k}|`
  (N m/s) over the first and the last ``window`` seconds, and their ratio
  :math:`c_{last}/c_{first}`.

The check holds (``ok``) when no start fails and the median ratio is at most ``ratio_bound``
(1.2: chattering at the end no more than 1.2x its value over the first 10 s).
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import numpy as np

from ..sim.built import Config
from ..sim.config import ConfigError
from ..sim.rollout import rollout
from . import families
from . import scenarios as S

WINDOW = 10.0
"""s: the chattering windows at the start and at the end."""
RATIO_BOUND = 1.2
"""The largest median chattering ratio (last window over the first) the check accepts."""

_stored = jax.jit(functools.partial(rollout, store=True))  # one program per config structure


def check(cfg: Config, starts: int = 8, seed: int = 0, window: float = WINDOW) -> dict:
    """The long-horizon measurements of the module docstring for the unbatched ``cfg`` at its
    own horizon (``cfg.sim.T`` must exceed two windows). Starts are the ``test`` split's of
    ``seed``. Returns plain numbers and lists (JSON-ready)."""
    T = cfg.sim.T
    if T < 2 * window:
        raise ConfigError(f"long-horizon check: horizon {T:g} s must be at least {2 * window:g} s")
    if starts < 1:
        raise ConfigError(f"long-horizon check: starts must be positive, got {starts}")
    spec = families.validate_spec({"rest": {"offset": [-1.0, 1.0]}, "paper": {"amplitude": [1.0, 1.0]}})
    batch = S.apply(cfg, S.sample(S.split_key(seed, "test"), spec, starts))
    res = _stored(batch)
    U = np.asarray(res.traj.U)  # (n, m, B)
    valid = np.asarray(res.traj.valid)
    w = round(window / cfg.sim.dt)
    tv = np.abs(np.diff(U[:, 1, :], axis=0)) + np.abs(np.diff(U[:, 2, :], axis=0))
    first, last = tv[:w].sum(0) / window, tv[-w:].sum(0) / window
    ratio = last / np.maximum(first, np.finfo(np.float64).tiny)
    failed = ~valid[-1]
    out = {
        "T": float(T),
        "starts": starts,
        "seed": seed,
        "window": window,
        "failed": int(failed.sum()),
        "t_fail": sorted(float(t) for t in np.asarray(res.metrics.t_div) if np.isfinite(t)),
        "chatter_first": first.tolist(),
        "chatter_last": last.tolist(),
        "chatter_ratio": ratio.tolist(),
        "chatter_ratio_median": float(np.median(ratio[~failed])) if (~failed).any() else None,
        "chatter_ratio_max": float(np.max(ratio[~failed])) if (~failed).any() else None,
        "zeta1_at_window": None,
        "zeta1_end": None,
    }
    z = res.traj.zeta1
    if z is not None:
        z = np.asarray(z)  # (n, 6, B)
        out["zeta1_at_window"] = z[w - 1].max(0).tolist()
        out["zeta1_end"] = z[-1].max(0).tolist()
    med = out["chatter_ratio_median"]
    out["ok"] = bool(out["failed"] == 0 and med is not None and med <= RATIO_BOUND)
    return out


def at_horizon(cfg: Config, T: float) -> Config:
    """``cfg`` with its horizon set to ``T`` seconds (the controller period kept)."""
    n = round(T / cfg.sim.dt)
    if n < 1 or abs(n * cfg.sim.dt - T) > 1e-9 * max(1.0, T):
        raise ConfigError(f"long-horizon check: {T:g} s is not a whole number of {cfg.sim.dt:g} s samples")
    return dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, n_steps=n))


def line(r: dict) -> str:
    """One console line of a :func:`check` result."""
    z = (
        ""
        if r["zeta1_end"] is None
        else (
            f"max zeta1 {max(r['zeta1_end']):.3g} at the end ({max(r['zeta1_at_window']):.3g} at "
            f"{r['window']:g} s); "
        )
    )
    med, mx = r["chatter_ratio_median"], r["chatter_ratio_max"]
    chat = "-" if med is None else f"median {med:.3g}, max {mx:.3g}"
    fails = f" (at {', '.join(f'{t:.2f}' for t in r['t_fail'])} s)" if r["t_fail"] else ""
    verdict = "holds" if r["ok"] else f"does not hold (bound: no failure, median ratio <= {RATIO_BOUND:g})"
    return (
        f"long horizon {r['T']:g} s, {r['starts']} rest starts: {r['failed']} failed{fails}; {z}"
        f"chattering last/first {r['window']:g} s {chat}: {verdict}"
    )


def markdown(rows: dict) -> str:
    """A table of :func:`check` results by label."""
    lines = [
        "| gains | failed | max zeta1, 10 s | max zeta1, end | chattering last/first (median, max) |",
        "|---|---|---|---|---|",
    ]
    for label, r in rows.items():
        z0 = "-" if r["zeta1_at_window"] is None else f"{max(r['zeta1_at_window']):.3g}"
        z1 = "-" if r["zeta1_end"] is None else f"{max(r['zeta1_end']):.3g}"
        med, mx = r["chatter_ratio_median"], r["chatter_ratio_max"]
        chat = "-" if med is None else f"{med:.3g}, {mx:.3g}"
        lines.append(f"| {label} | {r['failed']}/{r['starts']} | {z0} | {z1} | {chat} |")
    return "\n".join(lines) + "\n"
