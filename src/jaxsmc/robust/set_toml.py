"""A disturbance set (:class:`~jaxsmc.robust.sets.DisturbanceSet`) as TOML: the tables
``[disturbance]``, ``[model]``, ``[initial]``, ``[noise]`` and ``[airframe]`` read and checked
(:func:`from_dict`, :func:`load_set`; each error names the field and the allowed range), and
command-line bounds on top of a set (:func:`with_flags`)."""

from __future__ import annotations

import dataclasses
import math

from .._schema import ConfigError
from ..batch import families
from ..sim.config import read_toml
from .sets import OFFSET_GROUPS, DisturbanceSet

_SECTIONS = {
    "disturbance": ("K", "J", "D", "D_rate", "omega", "step_time", "rise"),
    "model": ("mass", "inertia", "drag"),
    "initial": (*OFFSET_GROUPS, "rest"),
    "noise": OFFSET_GROUPS,
    "airframe": tuple(families.FAMILIES["airframe"]),
}


def _range(name, v, lo=-math.inf, hi=math.inf):
    if (
        not isinstance(v, (list, tuple))
        or len(v) != 2
        or not all(isinstance(a, (int, float)) and not isinstance(a, bool) for a in v)
    ):
        raise ConfigError(f"{name}: expected a range [min, max], got {v!r}")
    a, b = float(v[0]), float(v[1])
    if not (math.isfinite(a) and math.isfinite(b)):
        raise ConfigError(f"{name}: must be finite, got {[a, b]}")
    if a > b:
        raise ConfigError(f"{name}: min {a:g} > max {b:g}")
    if a < lo or b > hi:
        raise ConfigError(f"{name}: range [{a:g}, {b:g}] outside the allowed [{lo:g}, {hi:g}]")
    return (a, b)


def _per_channel(name, v, lo_open=False):
    vals = [v] * 6 if isinstance(v, (int, float)) and not isinstance(v, bool) else v
    if not isinstance(vals, (list, tuple)) or len(vals) != 6:
        raise ConfigError(f"{name}: expected a number or 6 numbers (x, y, z, phi, theta, psi), got {v!r}")
    out = []
    for i, a in enumerate(vals):
        if isinstance(a, bool) or not isinstance(a, (int, float)) or not math.isfinite(a):
            raise ConfigError(f"{name}[{i}]: expected a finite number, got {a!r}")
        if a < 0 or (lo_open and a == 0):
            raise ConfigError(f"{name}[{i}]: must be {'> 0' if lo_open else '>= 0'}, got {a:g}")
        out.append(float(a))
    return tuple(out)


def _int(name, v, lo, hi):
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise ConfigError(f"{name}: expected an integer in [{lo}, {hi}], got {v!r}")
    return v


def from_dict(raw: dict) -> DisturbanceSet:
    """A validated set from its TOML tables (any key may be left out: the defaults of
    :class:`DisturbanceSet`); errors name the field and the allowed range."""
    if not isinstance(raw, dict):
        raise ConfigError(
            "disturbance set: expected tables [disturbance], [model], [initial], [noise], [airframe]"
        )
    base = DisturbanceSet()
    kw = {}
    for sec, table in raw.items():
        if sec not in _SECTIONS:
            raise ConfigError(f"disturbance set: unknown section [{sec}]; known: {', '.join(_SECTIONS)}")
        if not isinstance(table, dict):
            raise ConfigError(f"disturbance set: [{sec}] must be a table")
        for k in table:
            if k not in _SECTIONS[sec]:
                raise ConfigError(f"unknown key {sec}.{k!r}; known keys: {', '.join(_SECTIONS[sec])}")
    d = raw.get("disturbance", {})
    if "K" in d:
        kw["K"] = _int("disturbance.K", d["K"], 0, 16)
    if "J" in d:
        kw["J"] = _int("disturbance.J", d["J"], 0, 16)
    if "D" in d:
        kw["D"] = _per_channel("disturbance.D", d["D"])
    if "D_rate" in d:
        kw["D_rate"] = _per_channel("disturbance.D_rate", d["D_rate"], lo_open=True)
    if "omega" in d:
        kw["omega"] = _range("disturbance.omega", d["omega"], 0.0, 1e4)
    if "step_time" in d:
        kw["step_time"] = _range("disturbance.step_time", d["step_time"], 0.0, 1e6)
    if "rise" in d:
        r = d["rise"]
        if isinstance(r, bool) or not isinstance(r, (int, float)) or not math.isfinite(r) or r < 0:
            raise ConfigError(f"disturbance.rise: expected a number >= 0 (0: D/D_rate), got {r!r}")
        kw["rise"] = float(r)
    m = raw.get("model", {})
    for k in ("mass", "inertia"):
        if k in m:
            kw[k] = _range(f"model.{k}", m[k], -0.9, 10.0)
    if "drag" in m:
        kw["drag"] = _range("model.drag", m["drag"], -1.0, 10.0)
    ini = raw.get("initial", {})
    for k in OFFSET_GROUPS:
        if k in ini:
            kw[k] = _range(f"initial.{k}", ini[k], *((-1.5, 1.5) if k == "angle" else (-1e3, 1e3)))
    if "rest" in ini:
        if not isinstance(ini["rest"], bool):
            raise ConfigError(f"initial.rest: expected true or false, got {ini['rest']!r}")
        kw["rest"] = ini["rest"]
    nz = raw.get("noise", {})
    noise = list(base.noise)
    for i, k in enumerate(OFFSET_GROUPS):
        if k in nz:
            v = nz[k]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise ConfigError(f"noise.{k}: expected a standard deviation >= 0, got {v!r}")
            noise[i] = float(v)
    kw["noise"] = tuple(noise)
    if "airframe" in raw:  # the scenario family's checks and defaults
        table = families.validate_spec({"airframe": raw["airframe"]})["airframe"]
        kw["airframe"] = tuple((k, float(lo), float(hi)) for k, (lo, hi) in table.items())
    out = dataclasses.replace(base, **kw)
    if out.K == 0 and out.J == 0:
        raise ConfigError("disturbance: K and J are both 0 (no disturbance to search)")
    return out


def load_set(path: str | None) -> DisturbanceSet:
    """The set of a TOML file (None: the defaults)."""
    return DisturbanceSet() if path is None else from_dict(read_toml(path, "disturbance set file"))


def with_flags(dset: DisturbanceSet, **flags) -> DisturbanceSet:
    """``dset`` with command-line bounds on top (``D``, ``D_rate``: a number for every channel;
    ``omega``: a range; None leaves a bound as it is), validated like the file."""
    raw = dset.to_toml()
    for k, v in flags.items():
        if v is not None:
            raw["disturbance"][k] = v if not isinstance(v, tuple) else list(v)
    if dset.rise == 0:
        raw["disturbance"]["rise"] = 0.0
    return from_dict(raw)
