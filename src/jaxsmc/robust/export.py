r"""Worst scenarios as self-contained TOML files, and back.

One file per scenario, with every parameter another simulator needs to replay it:

* ``[meta]``: the method that found it, its rank, the precision, the formulas of the disturbance;
* ``[cost]``: the cost's name, its value as reported, and its scale (``tv0``, ``T``;
  :mod:`jaxsmc.robust.costs`);
* ``[disturbance]``: the ramps' rise time ``rise`` (s); ``[disturbance.<channel>]`` for
  x, y, z, phi, theta, psi: ``amplitude`` (m/s² or rad/s²), ``omega`` (rad/s) and ``phase``
  (rad) of its K sinusoids, ``step_time`` (s) and ``step_size`` of its J ramp steps, so that
  :math:`d(t) = \sum_k a_k\sin(\omega_k t + \varphi_k) + \sum_j s_j\,\mathrm{clip}((t - t_j)/\tau, 0, 1)`;
* ``[model]``: relative mismatch ``mass``, ``inertia`` (x, y, z), ``drag`` (6): the true plant has
  :math:`m(1 + \delta_m)`, ...; the controller keeps the nominal values;
* ``[initial]``: ``offset``, 12 numbers added to ``sim.x0`` in the state order
  (x, ẋ, y, ẏ, z, ż, φ, φ̇, θ, θ̇, ψ, ψ̇);
* ``[noise]``: ``std`` per group (position, velocity, angle, rate) and the noise stream's
  ``seed`` (:mod:`jaxsmc.dynamics.noise`);
* ``[airframe]`` (a set with an airframe table only): the airframe draw by key, in the units of the
  scenario family of that name (:mod:`jaxsmc.batch.scenarios`: factors of the motor time
  constants, relative changes, the minimum thrust's share, the sensing delay in s);
* ``[set]``: the bounds the scenario was searched in; ``[config]``: the whole simulator config
  (the gains attacked included).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import jax.numpy as jnp
import numpy as np

from .._schema import ConfigError
from .._version import __version__
from ..io import toml_dumps
from ..sim.config import validate
from ..sim.files import read_toml
from . import set_toml
from . import sets as Z

FORMULA = (
    "d_i(t) = sum_k amplitude_k sin(omega_k t + phase_k)"
    " + sum_j step_size_j clip((t - step_time_j)/rise, 0, 1)"
)


def scenario_dict(
    dset: Z.DisturbanceSet,
    p: Z.Point,
    i: int,
    *,
    raw: dict,
    cost: str,
    value: float,
    scale: dict,
    method: str,
    rank: int,
    dtype: str,
) -> dict:
    """Scenario ``i`` of the batch ``p`` as the tables of the module docstring."""
    col = lambda a: np.asarray(a, np.float64)[..., i]  # noqa: E731
    dist: dict[str, Any] = {"rise": float(dset.tau)}
    for c, ch in enumerate(Z.CHANNELS):
        dist[ch] = {
            "amplitude": col(p.amp)[c].tolist(),
            "omega": col(p.omega)[c].tolist(),
            "phase": col(p.phase)[c].tolist(),
            "step_time": col(p.step_time)[c].tolist(),
            "step_size": col(p.step_size)[c].tolist(),
        }
    extra = {}
    if dset.airframe:
        draws = dset.airframe_draws(col(p.airframe))
        extra["airframe"] = {k: (v.tolist() if np.ndim(v) else float(v)) for k, v in draws.items()}
    return {
        "meta": {
            "method": method,
            "rank": rank,
            "dtype": dtype,
            "jaxsmc": __version__,
            "disturbance": FORMULA,
        },
        "cost": {
            "name": cost,
            "value": float(value),
            "tv0": [float(v) for v in np.asarray(scale["tv0"])],
            "T": float(scale["T"]),
        },
        "disturbance": dist,
        "model": {
            "mass": float(col(p.mass)),
            "inertia": col(p.inertia).tolist(),
            "drag": col(p.drag).tolist(),
        },
        "initial": {"offset": col(p.offset).tolist()},
        "noise": {"std": col(p.noise).tolist(), "seed": int(np.asarray(p.seed)[i])},
        **extra,
        "set": dset.to_toml(),
        "config": raw,
    }


def write(path: str | Path, table: dict) -> Path:
    from ..io import atomic_write

    return atomic_write(path, toml_dumps(table))


def read(path: str | Path) -> dict:
    """A scenario file: ``raw`` (the validated config), ``set``, ``point`` (a batch of one, in
    the file's precision), ``cost``, ``value``, ``scale``, ``dtype`` and ``meta``."""
    t = read_toml(path, "scenario file")
    for sec in ("meta", "cost", "disturbance", "model", "initial", "noise", "set", "config"):
        if sec not in t:
            raise ConfigError(f"scenario file {str(path)!r}: no [{sec}] table (not a jaxsmc attack scenario)")
    dset = set_toml.from_dict(t["set"])
    dtype = np.float64 if t["meta"]["dtype"] == "float64" else np.float32
    d = t["disturbance"]
    rows = lambda key: np.asarray([d[ch][key] for ch in Z.CHANNELS], np.float64)  # noqa: E731
    arr = lambda a: jnp.asarray(np.asarray(a, np.float64)[..., None], dtype)  # noqa: E731
    K, J = dset.K, dset.J
    p = Z.Point(
        amp=arr(rows("amplitude").reshape(6, K)),
        omega=arr(rows("omega").reshape(6, K)),
        phase=arr(rows("phase").reshape(6, K)),
        step_time=arr(rows("step_time").reshape(6, J)),
        step_size=arr(rows("step_size").reshape(6, J)),
        mass=arr(t["model"]["mass"]),
        inertia=arr(t["model"]["inertia"]),
        drag=arr(t["model"]["drag"]),
        offset=arr(t["initial"]["offset"]),
        noise=arr(t["noise"]["std"]),
        airframe=arr(_airframe_column(dset, t.get("airframe"), path)),
        seed=jnp.asarray([t["noise"]["seed"]], jnp.uint32),
    )
    return {
        "raw": validate(t["config"]),
        "set": dset,
        "point": p,
        "cost": t["cost"]["name"],
        "value": float(t["cost"]["value"]),
        "scale": {"tv0": t["cost"]["tv0"], "T": t["cost"]["T"]},
        "dtype": t["meta"]["dtype"],
        "meta": t["meta"],
    }


def _airframe_column(dset: Z.DisturbanceSet, table: dict | None, path) -> np.ndarray:
    """The ``[airframe]`` table of a scenario file as the point's coordinates ``(n,)``."""
    if not dset.airframe:
        return np.zeros((0,))
    if not isinstance(table, dict):
        raise ConfigError(f"scenario file {str(path)!r}: its set has an airframe; the file has no [airframe]")
    vals = []
    for key, _, _ in dset.airframe:
        if key not in table:
            raise ConfigError(f"scenario file {str(path)!r}: airframe.{key} is missing")
        vals.extend(np.atleast_1d(np.asarray(table[key], np.float64)).tolist())
    return np.asarray(vals)
