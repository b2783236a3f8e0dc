"""A disturbance set (:class:`~jaxsmc.robust.sets.DisturbanceSet`) as TOML: the tables
``[disturbance]``, ``[model]``, ``[initial]``, ``[noise]`` and ``[airframe]`` read and checked
(:func:`from_dict`, :func:`load_set`; each error names the field and the allowed range), and
command-line bounds on top of a set (:func:`with_flags`)."""

from __future__ import annotations

import dataclasses

from .._schema import ConfigError, Field, check_value, did_you_mean
from ..batch import families
from ..sim.files import read_toml
from .sets import OFFSET_GROUPS, DisturbanceSet


def _range(lo: float, hi: float) -> Field:
    return Field("vec", lo, hi, length=2)


SCHEMA: dict[str, dict[str, Field]] = {
    "disturbance": {
        "K": Field("int", 0, 16),
        "J": Field("int", 0, 16),
        "D": Field("vec", 0.0, length=6),
        "D_rate": Field("vec", 0.0, None, True, length=6),
        "omega": _range(0.0, 1e4),
        "step_time": _range(0.0, 1e6),
        "rise": Field("real", 0.0),
    },
    "model": {"mass": _range(-0.9, 10.0), "inertia": _range(-0.9, 10.0), "drag": _range(-1.0, 10.0)},
    "initial": {
        **{k: _range(-1.5, 1.5) if k == "angle" else _range(-1e3, 1e3) for k in OFFSET_GROUPS},
        "rest": Field("bool"),
    },
    "noise": {k: Field("real", 0.0) for k in OFFSET_GROUPS},
    "airframe": {k: key.field for k, key in families.FAMILIES["airframe"].items()},
}
"""The fields of a set's tables (a range is ``[min, max]``, a per-channel bound one number or six
for x, y, z, φ, θ, ψ; ``disturbance.rise`` 0 means D/D_rate); ``[airframe]`` is the scenario
family's (:data:`jaxsmc.batch.families.FAMILIES`), checked by it."""


def _checked(name: str, field: Field, value):
    v = check_value(name, field, value)
    if field.kind == "vec" and field.length == 2:
        if v[0] > v[1]:
            raise ConfigError(f"{name}: min {v[0]:g} > max {v[1]:g}")
        return (v[0], v[1])
    return tuple(v) if field.kind == "vec" else v


def from_dict(raw: dict) -> DisturbanceSet:
    """A validated set from its TOML tables (any key may be left out: the defaults of
    :class:`DisturbanceSet`); errors name the field and the allowed range."""
    if not isinstance(raw, dict):
        raise ConfigError(
            "disturbance set: expected tables [disturbance], [model], [initial], [noise], [airframe]"
        )
    base = DisturbanceSet()
    for sec, table in raw.items():
        if sec not in SCHEMA:
            raise ConfigError(
                f"disturbance set: unknown section [{sec}]{did_you_mean(sec, SCHEMA)}; "
                f"known: {', '.join(SCHEMA)}"
            )
        if not isinstance(table, dict):
            raise ConfigError(f"disturbance set: [{sec}] must be a table")
        for k in table:
            if k not in SCHEMA[sec]:
                known = SCHEMA[sec]
                raise ConfigError(
                    f"unknown key {sec}.{k!r}{did_you_mean(k, known)}; known keys: {', '.join(known)}"
                )
    kw = {
        k: _checked(f"{sec}.{k}", SCHEMA[sec][k], v)
        for sec in ("disturbance", "model", "initial")
        for k, v in raw.get(sec, {}).items()
    }
    nz = raw.get("noise", {})
    kw["noise"] = tuple(
        _checked(f"noise.{k}", SCHEMA["noise"][k], nz[k]) if k in nz else base.noise[i]
        for i, k in enumerate(OFFSET_GROUPS)
    )
    if "airframe" in raw:  # the scenario family's checks and defaults
        table = families.table(families.validate_spec({"airframe": raw["airframe"]}).airframe)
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
