r"""The scenario families: what each draws, its keys with their defaults and allowed ranges
(:data:`FAMILIES`), the check of a spec (:func:`validate_spec`) and the packaged specs
(:func:`load_spec`); :mod:`jaxsmc.batch.scenarios` draws them.

A scenario spec (TOML) turns families on by naming their tables; each table's keys override the
family defaults in :data:`FAMILIES` (ranges are ``[min, max]``, drawn uniformly). Families combine:
the disturbances of all enabled families add up and **replace** the preset's disturbance; ``model``,
``initial`` and ``noise`` change the plant, the initial state and what the controller sees.

=========== ====================================================================================
family      what it draws (per scenario)
=========== ====================================================================================
``paper``   :math:`d_i = A\sin(\omega t)` on all six channels, :math:`A \in` ``amplitude``
``sines``   per channel K sinusoids, frequencies in ``freq`` (rad/s), random phases; amplitudes
            scaled so that :math:`|d_i| \le D` and :math:`|\dot d_i| \le \xi` (Assumption 2) with
            D in ``D`` and ξ in ``xi`` drawn per scenario; the bounds reached are reported
``gusts``   Dryden-style coloured noise on x, y, z (:class:`~jaxsmc.dynamics.disturbances.Gust`): intensity
            σ in ``sigma`` (m/s²) per axis, correlation time L/V with L in ``length_scale`` (m),
            V = ``airspeed`` (m/s)
``steps``   ``J`` steps per channel at times in ``time`` (s), sizes in ``size`` (breaks Assumption 2)
``model``   true plant mass, inertias and drags scaled by 1 + δ, δ in ``mass``, ``inertia``,
            ``drag``; the controller keeps the nominal model (model mismatch)
``initial`` offsets added to the preset's initial state: ``position`` (m), ``velocity`` (m/s),
            ``angle`` (rad), ``rate`` (rad/s)
``noise``   Gaussian measurement noise, standard deviations ``position``, ``velocity``,
            ``angle``, ``rate``
``rest``    a start at rest, level, hovering at the reference's starting point plus a position
            offset in ``offset`` (m, per axis); replaces the preset's initial state (``initial``
            offsets, if on, add to it)
``airframe`` the airframe's uncertainty, on the plant and the rotor actuator (needs
            ``actuator.kind = "rotors"``): motor time constants times a factor in ``tau_up`` and
            ``tau_down`` (drawn apart), ``kf``, ``km``, ``mass``, ``inertia`` (per axis), ``arm``
            and ``drag`` (all six) scaled by 1 + δ, the maximum thrust by 1 + δ with δ in
            ``t_max``, a minimum thrust of ``t_min`` times the maximum and a sensing delay
            in ``delay`` (s, on top of ``sim.delay``; fractions of a sample interpolated); the
            controller keeps the nominal plant and actuator (:func:`check_airframe`: every
            draw can hover)
=========== ====================================================================================

"""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path
from typing import Any, NamedTuple

from .._schema import ConfigError, Field, check_value, did_you_mean


class Key(NamedTuple):
    """A key of a family: its default and its schema (a range ``[min, max]`` is two numbers)."""

    default: Any
    field: Field


def _range(default: list, lo: float, hi: float) -> Key:
    return Key(default, Field("vec", lo, hi, length=2))


def _real(default: float, lo: float, hi: float) -> Key:
    return Key(default, Field("real", lo, hi))


def _count(default: int, lo: int, hi: int) -> Key:
    return Key(default, Field("int", lo, hi))


FAMILIES: dict[str, dict[str, Key]] = {
    "paper": {"amplitude": _range([0.5, 2.0], 0.0, 1e3), "omega": _real(1.0, 0.0, 1e3)},
    "sines": {
        "K": _count(3, 1, 16),
        "D": _range([0.2, 1.5], 0.0, 1e3),
        "xi": _range([0.5, 3.0], 0.0, 1e4),
        "freq": _range([0.2, 6.0], 0.0, 1e3),
    },
    "gusts": {
        "sigma": _range([0.0, 1.0], 0.0, 1e2),
        "length_scale": _range([30.0, 200.0], 1e-3, 1e5),
        "airspeed": _real(10.0, 1e-3, 1e3),
    },
    "steps": {
        "J": _count(2, 1, 16),
        "size": _range([-1.0, 1.0], -1e3, 1e3),
        "time": _range([1.0, 15.0], 0.0, 1e6),
    },
    "model": {
        "mass": _range([-0.2, 0.2], -0.9, 10.0),
        "inertia": _range([-0.2, 0.2], -0.9, 10.0),
        "drag": _range([-0.5, 0.5], -1.0, 10.0),
    },
    "initial": {
        "position": _range([-0.5, 0.5], -1e3, 1e3),
        "velocity": _range([-0.2, 0.2], -1e3, 1e3),
        "angle": _range([-0.2, 0.2], -1.5, 1.5),
        "rate": _range([-0.2, 0.2], -1e2, 1e2),
    },
    "noise": {
        "position": _real(0.005, 0.0, 1e2),
        "velocity": _real(0.01, 0.0, 1e2),
        "angle": _real(0.002, 0.0, 10.0),
        "rate": _real(0.01, 0.0, 1e2),
    },
    "rest": {"offset": _range([-1.0, 1.0], -1e3, 1e3)},
    "airframe": {
        "tau_up": _range([0.5, 2.0], 0.05, 20.0),
        "tau_down": _range([0.5, 2.0], 0.05, 20.0),
        "kf": _range([-0.1, 0.1], -0.9, 10.0),
        "km": _range([-0.5, 0.5], -0.99, 10.0),
        "mass": _range([-0.1, 0.1], -0.9, 10.0),
        "inertia": _range([-0.2, 0.2], -0.9, 10.0),
        "arm": _range([-0.05, 0.05], -0.5, 1.0),
        "t_max": _range([-0.25, 0.0], -0.9, 1.0),
        "t_min": _range([0.0, 0.03], 0.0, 0.5),
        "drag": _range([-0.5, 0.5], -1.0, 10.0),
        "delay": _range([0.0, 0.0], 0.0, 0.1),
    },
}
FAMILY_IDS = {name: i + 1 for i, name in enumerate(FAMILIES)}


def validate_spec(spec: dict) -> dict:
    """Fill defaults and check a spec against :data:`FAMILIES`' schema: known families and keys,
    numbers in range, ``min <= max`` (a single number for a range fixes its value)."""
    if not isinstance(spec, dict) or not spec:
        raise ConfigError(f"scenario spec: expected at least one family table ({', '.join(FAMILIES)})")
    out: dict[str, dict] = {}
    for fam, table in spec.items():
        if fam not in FAMILIES:
            raise ConfigError(
                f"unknown scenario family {fam!r}{did_you_mean(fam, FAMILIES)}; known: {', '.join(FAMILIES)}"
            )
        if not isinstance(table, dict):
            raise ConfigError(f"{fam}: expected a table")
        fields = FAMILIES[fam]
        for key in table:
            if key not in fields:
                raise ConfigError(
                    f"unknown key {fam}.{key!r}{did_you_mean(key, fields)}; known keys: {', '.join(fields)}"
                )
        out[fam] = {}
        for key, k in fields.items():
            v = check_value(f"{fam}.{key}", k.field, table.get(key, k.default))
            if k.field.kind == "vec" and v[0] > v[1]:
                raise ConfigError(f"{fam}.{key}: min {v[0]:g} > max {v[1]:g}")
            out[fam][key] = v
    return out


def family_names() -> list[str]:
    d = resources.files("jaxsmc").joinpath("presets", "scenarios")
    return sorted(p.name[:-5] for p in d.iterdir() if p.name.endswith(".toml"))


def load_spec(name_or_path: str) -> dict:
    """A packaged spec by name (``mixed``, ``paper``, ``sines``, ...) or a TOML file, validated."""
    if name_or_path.endswith(".toml") or Path(name_or_path).exists():
        try:
            raw = tomllib.loads(Path(name_or_path).read_text())
        except FileNotFoundError:
            raise ConfigError(f"scenario file {name_or_path!r} does not exist") from None
        except tomllib.TOMLDecodeError as err:
            raise ConfigError(f"scenario file {name_or_path!r} is not valid TOML: {err}") from None
    else:
        names = family_names()
        if name_or_path not in names:
            raise ConfigError(
                f"unknown scenario family {name_or_path!r}; packaged: {', '.join(names)}"
                " (or give a .toml file)"
            )
        raw = tomllib.loads(
            resources.files("jaxsmc").joinpath("presets", "scenarios", f"{name_or_path}.toml").read_text()
        )
    return validate_spec(raw)


def check_airframe(spec: dict, raw: dict) -> None:
    """The ``airframe`` family of ``spec`` against a validated config ``raw``: it needs the rotor
    actuator, and its weakest draw (least thrust coefficient and maximum thrust, most mass) must
    still hover; a :class:`ConfigError` naming the field otherwise."""
    if "airframe" not in spec:
        return
    if raw["actuator"]["kind"] != "rotors":
        raise ConfigError(
            f"airframe: perturbs the rotors; the config's actuator.kind is {raw['actuator']['kind']!r}"
        )
    a, act, p = spec["airframe"], raw["actuator"], raw["plant"]
    thrust = 4 * act["kf"] * (1 + a["kf"][0]) * act["w_max"] ** 2 * (1 + a["t_max"][0])
    weight = p["m"] * (1 + a["mass"][1]) * p["g"]
    if thrust <= weight:
        raise ConfigError(
            f"airframe.t_max: the weakest draw (kf {a['kf'][0]:+g}, t_max {a['t_max'][0]:+g}, mass "
            f"{a['mass'][1]:+g}) has thrust-to-weight {thrust / weight:.3g} <= 1: it cannot hover"
        )
