"""Configurations: TOML presets in the package, validated on load, built into pytrees.

A raw configuration is a nested ``dict`` of sections (:data:`SECTIONS`: ``plant``, ``sim``,
``termination``, ``reference``, ``disturbance``, ``controller``, ``gains``, ``metrics``,
``actuator``, ``scale``). :func:`load` reads a
preset or file, applies ``--set``-style overrides and a gains file, and validates every field against
:data:`SCHEMA` (names, types, lengths, ranges), raising :class:`ConfigError` with the dotted field
name. :func:`jaxsmc.sim.built.build` turns a validated dict into a
:class:`~jaxsmc.sim.built.Config` pytree in float32 or float64.

Preset values are data: ``presets/<name>.toml``. The ``paper`` preset is the project's reading of
the source paper (``shared/SPEC.md``); its choices marked *(reading)* are documented in the file.
"""

from __future__ import annotations

import copy
import dataclasses
import sys
from pathlib import Path
from typing import Any

from .. import registry
from .._schema import ConfigError, Field, check_value, did_you_mean
from .._schema import any_real as _any
from .._schema import nonneg as _nonneg
from .._schema import pos as _pos
from ..control import smc as _smc  # noqa: F401  (registers the built-in controllers)
from ..control.references import REFERENCE_DEFAULTS, REFERENCE_FIELDS
from ..dynamics import actuators as _actuators  # noqa: F401  (registers the built-in actuators)
from ..dynamics import disturbances as _disturbances  # noqa: F401  (registers the disturbance kinds)
from ..dynamics import plant as _plant  # noqa: F401  (registers the built-in plants)
from .files import parse_value
from .integrators import INTEGRATORS

__all__ = [
    "ConfigError",
    "Field",
    "SECTIONS",
    "apply_overrides",
    "check_value",
    "gain_specs",
    "load",
    "validate",
]

SCHEMA: dict[str, dict[str, Field]] = {
    "sim": {
        "dt": _pos(),
        "T": _pos(),
        "integrator": Field("str", choices=tuple(INTEGRATORS)),
        "x0": _any(12),
        "plant_dt": _nonneg(),
        "delay": Field("int", 0.0),
    },
    "termination": {"divergence_bound": _pos(), "tilt_bound": Field("real", 0.0, 180.0)},
    "metrics": {"tol": _pos(), "cutoff_hz": _pos(), "tv_from": _nonneg()},
    "scale": {"length": _pos(), "accel": _nonneg(), "ang_accel": _nonneg()},
}
"""The fixed sections. ``reference``, ``controller``, ``gains``, ``actuator``, ``plant`` and
``disturbance`` depend on the kinds chosen (:func:`fields_of`: a stage's ``fields``); ``sim.x0``
has the size of the plant's ``x0_names``."""

SECTIONS = (
    "plant",
    "sim",
    "termination",
    "disturbance",
    "controller",
    "gains",
    "metrics",
    "reference",
    "actuator",
    "scale",
)
OPTIONAL = {
    "actuator": {"kind": "ideal"},
    "scale": {"length": 1.0, "accel": 1.0, "ang_accel": 1.0},
    "termination": {},
}
"""Sections a config of the flat layout may lack, with what they default to."""
FIELD_DEFAULTS = {
    "sim": {"plant_dt": 0.0, "delay": 0},
    "termination": {"divergence_bound": 1.0e4, "tilt_bound": 0.0},
}
"""Keys of the fixed sections that a config may leave out: ``sim.plant_dt`` (the plant's
integration step, s; 0 means ``sim.dt``: the controller and the plant at one rate),
``sim.delay`` (measurement delay, whole controller samples), and when a rollout ends as a
divergence (``[termination]``): ``divergence_bound`` (any state component beyond it, or a
non-finite input) and ``tilt_bound`` (degrees: a roll or pitch beyond it, a tumble; 0: no such
check)."""
MOVED = {
    "sim.divergence_bound": "termination.divergence_bound",
    "sim.tilt_bound": "termination.tilt_bound",
    "command_filter.wn": "controller.wn",
}
"""Keys that moved to another section: an error names where they went."""
KIND_DEFAULTS = {"controller": "smc", "plant": "quadrotor", "actuator": "ideal", "disturbance": "sine"}
STAGES = {
    "controller": registry.CONTROLLERS,
    "plant": registry.PLANTS,
    "actuator": registry.ACTUATORS,
    "disturbance": registry.DISTURBANCES,
}
"""The sections whose ``kind`` selects a registered stage, and its registry table."""
SURFACES = registry.SURFACES  # the registered surfaces (callers of the flat layout read it here)


def _kind(raw: dict, section: str) -> str:
    return raw.get(section, {}).get("kind", KIND_DEFAULTS[section])


def _stage(raw: dict, section: str):
    kind = _kind(raw, section)
    table = STAGES[section]
    if not isinstance(kind, str) or kind not in table:
        raise ConfigError(f"{section}.kind: expected one of {', '.join(table)}, got {kind!r}")
    return table[kind]


def _kind_field(section: str) -> Field:
    return Field("str", choices=tuple(STAGES[section]))


def _controller_fields(ctrl) -> dict[str, Field]:
    """A controller's ``[controller]`` schema: its fields (with the registry's choices) and its
    own parameters (``PARAMS``)."""
    choices = ctrl.choices()
    fields = {
        k: dataclasses.replace(f, choices=tuple(choices.get(k, f.choices))) for k, f in ctrl.fields.items()
    }
    return {**fields, **{k: g.field for k, g in ctrl.PARAMS.items()}}


def gain_specs(raw: dict) -> dict:
    """The gain table of ``raw``'s controller (``[gains]`` field name -> GainSpec)."""
    ctrl = _stage(raw, "controller")
    section = {**ctrl.field_defaults, **raw.get("controller", {})}
    return ctrl.gain_specs(section)


def tunable_specs(raw: dict) -> dict:
    """What a tuning of ``raw``'s controller may change (name -> GainSpec): its gains and its own
    parameters (``PARAMS``: the sliding-mode cascade's ``wn``)."""
    return {**gain_specs(raw), **_stage(raw, "controller").PARAMS}


def fields_of(raw: dict, section: str) -> dict[str, Field]:
    """The schema of ``section`` for the kinds ``raw`` chooses."""
    if section == "reference":
        kind = raw.get("reference", {}).get("kind")
        fields = {"kind": Field("str", choices=tuple(REFERENCE_FIELDS))}
        fields.update(REFERENCE_FIELDS.get(kind, {}))
        return fields
    if section == "controller":
        return {"kind": _kind_field("controller"), **_controller_fields(_stage(raw, "controller"))}
    if section == "gains":
        return {k: g.field for k, g in gain_specs(raw).items()}
    if section in ("actuator", "plant", "disturbance"):
        return {"kind": _kind_field(section), **_stage(raw, section).fields}
    fields = dict(SCHEMA[section])
    if section == "sim":
        fields["x0"] = _any(len(_stage(raw, "plant").x0_names))
    return fields


def _defaults(raw: dict, section: str) -> dict:
    """What a missing key of ``section`` defaults to (stage kinds, a controller's field defaults,
    gains with a default value)."""
    out: dict[str, Any] = {"kind": KIND_DEFAULTS[section]} if section in KIND_DEFAULTS else {}
    out.update(FIELD_DEFAULTS.get(section, {}))
    if section == "controller":
        ctrl = _stage(raw, "controller")
        out.update({k: g.default for k, g in ctrl.PARAMS.items() if g.default is not None})
        out.update(ctrl.field_defaults)
    if section == "gains":
        out.update({k: g.default for k, g in gain_specs(raw).items() if g.default is not None})
    if section in ("actuator", "plant", "disturbance"):
        out.update(_stage(raw, section).field_defaults)
    return out


def validate(raw: dict) -> dict:
    """Check every section and field of ``raw``; return a normalised deep copy.

    Raises:
        ConfigError: naming the first offending field (unknown, missing, wrong type or length,
            out of range, NaN) or a cross-field rule (``T`` a multiple of ``dt``; cut-off below
            Nyquist).
    """
    if not isinstance(raw, dict):
        raise ConfigError("configuration: expected a table of sections")
    for section in raw:
        if section not in SECTIONS:
            for key in raw[section] if isinstance(raw[section], dict) else ():
                if f"{section}.{key}" in MOVED:  # a section that is gone, such as [command_filter]
                    raise ConfigError(f"{section}.{key}: moved to {MOVED[f'{section}.{key}']}")
            raise ConfigError(
                f"unknown section {section!r}{did_you_mean(section, SECTIONS)}; "
                f"known sections: {', '.join(SECTIONS)}"
            )
    raw = {**{k: v for k, v in OPTIONAL.items() if k not in raw}, **raw}
    out: dict[str, dict] = {}
    for section in SECTIONS:
        given = raw.get(section)
        if not isinstance(given, dict):
            raise ConfigError(f"{section}: missing section")
        # kinds first: the rest of the schema depends on them (controller before gains)
        view = {**raw, **out, section: given}
        fields = fields_of(view, section)
        if section == "gains":
            given = _drop_unselected_gains(given, fields)
        for key in given:
            if key not in fields:
                moved = MOVED.get(f"{section}.{key}")
                if moved is not None:
                    raise ConfigError(f"{section}.{key}: moved to {moved}")
                raise ConfigError(
                    f"unknown key {section}.{key!r}{did_you_mean(key, fields)}; "
                    f"known keys: {', '.join(fields)}"
                )
        given = {**_defaults(view, section), **given}
        out[section] = {}
        for key, spec in fields.items():
            if key not in given:
                whose = f"; {_gain_owner(view, key)} declares no default" if section == "gains" else ""
                raise ConfigError(f"{section}.{key}: missing (expected {spec.describe()}){whose}")
            out[section][key] = check_value(f"{section}.{key}", spec, given[key])
    dt, T = out["sim"]["dt"], out["sim"]["T"]
    horizon_steps(dt, T)
    substeps(out["sim"])  # the controller period a whole multiple of the plant step
    for section in ("controller", "actuator"):
        _stage(out, section).validate(out[section], out)
    if out["metrics"]["cutoff_hz"] >= 0.5 / dt:
        raise ConfigError(f"metrics.cutoff_hz: must be below the Nyquist frequency {0.5 / dt:g} Hz")
    check_tv_from(out["metrics"]["tv_from"], T)
    return out


def horizon_steps(dt: float, T: float) -> int:
    """The samples of a horizon ``T`` (s) at period ``dt``; a :class:`ConfigError` when ``T`` is
    not a whole multiple of ``dt``."""
    n = round(T / dt)
    if n < 1 or abs(n * dt - T) > 1e-9 * max(T, 1.0):
        raise ConfigError(f"sim.T: {T:g} s is not a whole multiple of sim.dt = {dt:g} s")
    return n


def check_tv_from(tv_from: float, T: float) -> None:
    """The chattering index's start ``metrics.tv_from`` must lie inside the horizon."""
    if tv_from >= T:
        raise ConfigError(f"metrics.tv_from: must be below the horizon sim.T = {T:g} s, got {tv_from:g}")


def _gain_owner(raw: dict, gain: str) -> str:
    """The stage a gain of ``raw``'s controller belongs to, for an error (``switching law 'x'``)."""
    for what, table in (("sliding surface", registry.SURFACES), ("switching law", registry.SWITCHING)):
        for stage in table.values():
            if gain in stage.GAINS:
                return f"{what} {stage.name!r}"
    return f"controller {_kind(raw, 'controller')!r}"


_SAID: set = set()


def _drop_unselected_gains(given: dict, fields: dict) -> dict:
    """``[gains]`` without the gains of a registered switching law that the config no longer
    selects (a preset's ``zeta1_max`` after ``controller.switching = "adaptive_st"``), said once
    on stderr; any other unknown key stays, for the unknown-key error (a sliding-mode gain on a
    PID config among them)."""
    laws = list(registry.SWITCHING.values())
    owned = {g for law in laws for g in law.GAINS}
    if not any(k in owned for k in fields):  # the controller has no switching law: nothing to swap
        return given
    dropped = sorted(k for k in given if k not in fields and k in owned)
    if dropped:
        # the law they came from: the smallest one that has every dropped gain (a law extending
        # another shares its gains), else the owner of the first
        whole = [law for law in laws if set(dropped) <= set(law.GAINS)]
        law = (
            min(whole, key=lambda w: len(w.GAINS))
            if whole
            else next(w for w in laws if dropped[0] in w.GAINS)
        )
        _say_once(f"note: gains {', '.join(dropped)} dropped: {law.name!r} is not selected")
    return {k: v for k, v in given.items() if k not in dropped}


def _say_once(note: str) -> None:
    """``note`` on stderr, once per process."""
    if note not in _SAID:
        _SAID.add(note)
        print(note, file=sys.stderr)


def substeps(sim: dict) -> int:
    """Plant steps per controller sample, ``sim.dt / sim.plant_dt`` (1 when ``plant_dt`` is 0);
    a :class:`ConfigError` when it is not a whole number."""
    dt, h = sim["dt"], sim["plant_dt"]
    if h == 0:
        return 1
    n = round(dt / h)
    if n < 1 or abs(n * h - dt) > 1e-9 * dt:
        raise ConfigError(
            f"sim.dt: the controller period {dt:g} s is not a whole multiple of the plant step "
            f"sim.plant_dt = {h:g} s"
        )
    return n


def apply_overrides(raw: dict, overrides: list[str] | list[tuple[str, Any]] | dict) -> dict:
    """Apply ``KEY=VALUE`` overrides (``gains.lam1=[90,80,70,80,80,90]``, ``sim.T=5``) to a copy of
    ``raw``. Setting ``reference.kind`` resets the reference to that kind's defaults first; setting
    ``controller.kind``, ``actuator.kind`` or ``disturbance.kind`` resets that section (and, for a
    controller, the gains) to the new kind's defaults; setting ``plant.kind`` keeps the keys the
    new kind has (the same airframe as another model) and drops the others."""
    raw = copy.deepcopy(raw)
    if isinstance(overrides, dict):
        items = list(overrides.items())
    else:
        items = [o if isinstance(o, tuple) else _split(o) for o in overrides]
    items = sorted(items, key=lambda kv: not kv[0].endswith(".kind"))
    for key, value in items:
        parts = key.split(".")
        if key in MOVED:
            raise ConfigError(f"{key}: moved to {MOVED[key]}")
        if len(parts) != 2 or parts[0] not in SECTIONS:
            raise ConfigError(
                f"unknown key {key!r}; keys are SECTION.FIELD with SECTION in {', '.join(SECTIONS)}"
            )
        section, field = parts
        value = parse_value(value) if isinstance(value, str) else value
        if key == "reference.kind":
            if value not in REFERENCE_DEFAULTS:
                raise ConfigError(
                    f"reference.kind: expected one of {', '.join(REFERENCE_DEFAULTS)}, got {value!r}"
                )
            raw["reference"] = {"kind": value, **REFERENCE_DEFAULTS[value]}
            continue
        if key in ("controller.kind", "actuator.kind", "disturbance.kind"):
            if _kind(raw, section) != value:
                raw[section] = {"kind": value}
                _stage(raw, section)  # an unknown kind is named here
                if section == "controller":
                    raw["gains"] = {}
            continue
        if key == "plant.kind":  # the same airframe, another model: the keys the new kind knows stay
            if _kind(raw, "plant") != value:
                old = raw.get("plant", {})
                raw["plant"] = {"kind": value}
                known = _stage(raw, "plant").fields
                raw["plant"].update({k: v for k, v in old.items() if k in known})
            continue
        if field not in fields_of(raw, section):
            raise ConfigError(
                f"unknown key {key!r}{did_you_mean(field, fields_of(raw, section))}; "
                f"known keys of {section}: {', '.join(fields_of(raw, section))}"
            )
        raw.setdefault(section, {})[field] = value
    return raw


def _split(item: str) -> tuple[str, str]:
    if "=" not in item:
        raise ConfigError(f"--set expects KEY=VALUE, got {item!r}")
    key, value = item.split("=", 1)
    return key.strip(), value.strip()


def resolve_source(preset: str, file: str | Path | None = None) -> tuple[dict, dict]:
    """The raw config of ``file`` (a TOML file) or else ``preset`` (a packaged preset's name, or
    a file), its bases merged in (``extends``, :mod:`jaxsmc.sim.layers`), and where each value
    came from."""
    from . import layers

    if file is None:
        return layers.resolve(preset)
    f = str(file)
    return layers.resolve(f if f.endswith(".toml") or "/" in f else f"./{f}")


def load(
    preset: str = "paper",
    *,
    file: str | Path | None = None,
    overrides=(),
    gains_file: str | Path | None = None,
    surface: str | None = None,
    strict: bool = False,
    quiet: bool = False,
) -> dict:
    """Read a preset (or a config ``file``; either may extend another, :func:`resolve_source`),
    apply the overrides that choose stages (the
    ``[controller]`` keys and every ``*.kind``: they decide which gains there are), a gains file,
    a surface choice and the other overrides, in that order, and validate; then the gains file's
    ``[meta]`` against the result (:func:`~jaxsmc.sim.gains_file.check_gains_meta`, ``strict``).
    ``quiet``: no note on the console about the controller taken. Returns the validated raw
    dict."""
    from .gains_file import apply_gains_file, check_gains_meta, packaged_controller

    raw = resolve_source(preset, file)[0]
    items = list(overrides.items()) if isinstance(overrides, dict) else [_split(o) for o in overrides]
    stages = lambda key: key.startswith("controller.") or key.endswith(".kind")  # noqa: E731
    own_kind = _kind(raw, "controller")
    raw = apply_overrides(raw, {k: v for k, v in items if stages(k)})
    if gains_file is None and _kind(raw, "controller") != own_kind:
        raw = packaged_controller(raw, preset if file is None else None, own_kind, quiet)
        raw = apply_overrides(
            raw, {k: v for k, v in items if k.startswith("controller.") and k != "controller.kind"}
        )
    if gains_file is not None:
        raw = apply_gains_file(raw, gains_file)
    if surface is not None:
        raw = apply_overrides(raw, {"controller.surface": surface})
    raw = validate(apply_overrides(raw, [(k, v) for k, v in items if not stages(k)]))
    if gains_file is not None:
        check_gains_meta(raw, gains_file, strict)
    return raw
