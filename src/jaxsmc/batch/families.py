r"""The scenario families: what each draws, one frozen class per family whose fields are its keys
with their defaults and allowed ranges (:class:`Paper`, ..., :class:`Airframe`; the table
:data:`FAMILIES`), a validated spec (:class:`Spec`, from :func:`validate_spec`) and the packaged
specs (:func:`load_spec`); :mod:`jaxsmc.batch.scenarios` draws them.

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

import dataclasses
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any, NamedTuple

from .._schema import ConfigError, Field, check_value, did_you_mean, freeze, thaw


class Key(NamedTuple):
    """A key of a family: its default and its schema (a range ``[min, max]`` is two numbers)."""

    default: Any
    field: Field


def _key(default, field: Field) -> Any:
    """A family key: its default and its schema."""
    return dataclasses.field(default=default, metadata={"field": field})


def _range(default: tuple[float, float], lo: float, hi: float) -> Any:
    return _key(default, Field("vec", lo, hi, length=2))


def _real(default: float, lo: float, hi: float) -> Any:
    return _key(default, Field("real", lo, hi))


def _count(default: int, lo: int, hi: int) -> Any:
    return _key(default, Field("int", lo, hi))


Range = tuple[float, float]
"""A range ``(min, max)``, drawn uniformly."""


@dataclasses.dataclass(frozen=True)
class Paper:
    """``[paper]``: the paper's sine on all six channels."""

    amplitude: Range = _range((0.5, 2.0), 0.0, 1e3)
    omega: float = _real(1.0, 0.0, 1e3)


@dataclasses.dataclass(frozen=True)
class Sines:
    """``[sines]``: K sinusoids per channel within Assumption 2's bounds."""

    K: int = _count(3, 1, 16)
    D: Range = _range((0.2, 1.5), 0.0, 1e3)
    xi: Range = _range((0.5, 3.0), 0.0, 1e4)
    freq: Range = _range((0.2, 6.0), 0.0, 1e3)


@dataclasses.dataclass(frozen=True)
class Gusts:
    """``[gusts]``: Dryden-style coloured noise on x, y, z."""

    sigma: Range = _range((0.0, 1.0), 0.0, 1e2)
    length_scale: Range = _range((30.0, 200.0), 1e-3, 1e5)
    airspeed: float = _real(10.0, 1e-3, 1e3)


@dataclasses.dataclass(frozen=True)
class Steps:
    """``[steps]``: J steps per channel."""

    J: int = _count(2, 1, 16)
    size: Range = _range((-1.0, 1.0), -1e3, 1e3)
    time: Range = _range((1.0, 15.0), 0.0, 1e6)


@dataclasses.dataclass(frozen=True)
class Model:
    """``[model]``: the true plant's mass, inertias and drags scaled by 1 + δ."""

    mass: Range = _range((-0.2, 0.2), -0.9, 10.0)
    inertia: Range = _range((-0.2, 0.2), -0.9, 10.0)
    drag: Range = _range((-0.5, 0.5), -1.0, 10.0)


@dataclasses.dataclass(frozen=True)
class Initial:
    """``[initial]``: offsets of the initial state."""

    position: Range = _range((-0.5, 0.5), -1e3, 1e3)
    velocity: Range = _range((-0.2, 0.2), -1e3, 1e3)
    angle: Range = _range((-0.2, 0.2), -1.5, 1.5)
    rate: Range = _range((-0.2, 0.2), -1e2, 1e2)


@dataclasses.dataclass(frozen=True)
class Noise:
    """``[noise]``: measurement noise standard deviations."""

    position: float = _real(0.005, 0.0, 1e2)
    velocity: float = _real(0.01, 0.0, 1e2)
    angle: float = _real(0.002, 0.0, 10.0)
    rate: float = _real(0.01, 0.0, 1e2)


@dataclasses.dataclass(frozen=True)
class Rest:
    """``[rest]``: a start at rest at an offset position."""

    offset: Range = _range((-1.0, 1.0), -1e3, 1e3)


@dataclasses.dataclass(frozen=True)
class Airframe:
    """``[airframe]``: the airframe's uncertainty on the plant and the rotors."""

    tau_up: Range = _range((0.5, 2.0), 0.05, 20.0)
    tau_down: Range = _range((0.5, 2.0), 0.05, 20.0)
    kf: Range = _range((-0.1, 0.1), -0.9, 10.0)
    km: Range = _range((-0.5, 0.5), -0.99, 10.0)
    mass: Range = _range((-0.1, 0.1), -0.9, 10.0)
    inertia: Range = _range((-0.2, 0.2), -0.9, 10.0)
    arm: Range = _range((-0.05, 0.05), -0.5, 1.0)
    t_max: Range = _range((-0.25, 0.0), -0.9, 1.0)
    t_min: Range = _range((0.0, 0.03), 0.0, 0.5)
    drag: Range = _range((-0.5, 0.5), -1.0, 10.0)
    delay: Range = _range((0.0, 0.0), 0.0, 0.1)


@dataclasses.dataclass(frozen=True)
class Spec:
    """A validated scenario spec (:func:`validate_spec`): the settings of each enabled family,
    None for a family that is off; frozen and hashable (it keys the compiled sampler)."""

    paper: Paper | None = None
    sines: Sines | None = None
    gusts: Gusts | None = None
    steps: Steps | None = None
    model: Model | None = None
    initial: Initial | None = None
    noise: Noise | None = None
    rest: Rest | None = None
    airframe: Airframe | None = None

    def enabled(self) -> tuple[str, ...]:
        """The names of the families that are on, in :data:`FAMILIES`' order."""
        return tuple(f for f in FAMILY_CLASSES if getattr(self, f) is not None)

    def to_dict(self) -> dict[str, dict[str, Any]]:
        """The TOML tables of the enabled families (every key; ranges as lists): what an
        evaluation's manifest holds, and :func:`validate_spec` gives this spec back."""
        return {f: table(getattr(self, f)) for f in self.enabled()}


def table(family) -> dict[str, Any]:
    """One family's settings as a TOML table (ranges as lists)."""
    return {f.name: thaw(getattr(family, f.name)) for f in dataclasses.fields(family)}


FAMILY_CLASSES: dict[str, Any] = {
    "paper": Paper,
    "sines": Sines,
    "gusts": Gusts,
    "steps": Steps,
    "model": Model,
    "initial": Initial,
    "noise": Noise,
    "rest": Rest,
    "airframe": Airframe,
}
"""Each family's frozen settings class, by name (the order of :class:`Spec`)."""

FAMILIES: dict[str, dict[str, Key]] = {
    fam: {f.name: Key(f.default, f.metadata["field"]) for f in dataclasses.fields(cls)}
    for fam, cls in FAMILY_CLASSES.items()
}
"""Every family's keys with their defaults and schema (read off the classes)."""

FAMILY_IDS = {name: i + 1 for i, name in enumerate(FAMILIES)}


def validate_spec(spec: dict) -> Spec:
    """Fill defaults and check a spec (TOML tables, one per enabled family) against :data:`FAMILIES`'
    schema: known families and keys, numbers in range, ``min <= max`` (a single number for a range
    fixes its value). Returns the frozen :class:`Spec`."""
    if not isinstance(spec, dict) or not spec:
        raise ConfigError(f"scenario spec: expected at least one family table ({', '.join(FAMILIES)})")
    out: dict[str, Any] = {}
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
        values = {}
        for key, k in fields.items():
            v = check_value(f"{fam}.{key}", k.field, table.get(key, thaw(k.default)))
            if k.field.kind == "vec" and v[0] > v[1]:
                raise ConfigError(f"{fam}.{key}: min {v[0]:g} > max {v[1]:g}")
            values[key] = freeze(v)
        out[fam] = FAMILY_CLASSES[fam](**values)
    return Spec(**out)


def family_names() -> list[str]:
    d = resources.files("jaxsmc").joinpath("presets", "scenarios")
    return sorted(p.name[:-5] for p in d.iterdir() if p.name.endswith(".toml"))


def load_spec(name_or_path: str) -> Spec:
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


def check_airframe(spec: Spec, raw: dict) -> None:
    """The ``airframe`` family of ``spec`` against a validated config ``raw``: it needs the rotor
    actuator, and its weakest draw (least thrust coefficient and maximum thrust, most mass) must
    still hover; a :class:`ConfigError` naming the field otherwise."""
    a = spec.airframe
    if a is None:
        return
    if raw["actuator"]["kind"] != "rotors":
        raise ConfigError(
            f"airframe: perturbs the rotors; the config's actuator.kind is {raw['actuator']['kind']!r}"
        )
    act, p = raw["actuator"], raw["plant"]
    thrust = 4 * act["kf"] * (1 + a.kf[0]) * act["w_max"] ** 2 * (1 + a.t_max[0])
    weight = p["m"] * (1 + a.mass[1]) * p["g"]
    if thrust <= weight:
        raise ConfigError(
            f"airframe.t_max: the weakest draw (kf {a.kf[0]:+g}, t_max {a.t_max[0]:+g}, mass "
            f"{a.mass[1]:+g}) has thrust-to-weight {thrust / weight:.3g} <= 1: it cannot hover"
        )
