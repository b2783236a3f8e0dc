"""Gains files and the airframes' own controllers: a tuning run's ``gains.toml`` applied to a
raw config (:func:`apply_gains_file`), its ``[meta]`` checked against the config it lands on
(:func:`check_gains_meta`, :func:`airframe_hash`), and the controller an airframe ships for a
controller kind (:func:`packaged_controller_file`, ``presets/controllers/<preset>-<kind>.toml`` or
``<stem>-<kind>.toml`` beside a config file).
"""

from __future__ import annotations

import copy
import sys
import tomllib
from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path

from .config import ConfigError, _kind, _say_once, _stage, gain_specs
from .files import read_toml


def apply_gains_file(raw: dict, path: str | Path) -> dict:
    """Override ``[gains]`` (any subset) from a gains TOML file such as a tuning run's ``gains.toml``;
    an optional ``[controller]`` table sets the controller's own tuned parameters (its ``PARAMS``:
    the sliding-mode cascade's ``wn``); ``[meta]`` is informational."""
    data = read_toml(path, "gains file")
    for section in data:
        if section == "command_filter":
            raise ConfigError(f"gains file {str(path)!r}: [command_filter] wn moved to [controller] wn")
        if section not in ("gains", "controller", "meta"):
            raise ConfigError(
                f"gains file {str(path)!r}: unknown section {section!r} "
                "(expected [gains], optionally [controller] and [meta])"
            )
    gains = data.get("gains")
    if not isinstance(gains, dict) or not gains:
        raise ConfigError(f"gains file {str(path)!r}: no [gains] table")
    _check_controller(data.get("meta", {}), _kind(raw, "controller"), path)
    raw = copy.deepcopy(raw)
    raw.setdefault("gains", {})
    for key, value in gains.items():
        if key not in gain_specs(raw):
            raise ConfigError(f"gains file {str(path)!r}: unknown key gains.{key!r}")
        raw["gains"][key] = value
    own = _stage(raw, "controller").PARAMS
    for key, value in data.get("controller", {}).items():
        if key not in own:
            raise ConfigError(
                f"gains file {str(path)!r}: controller.{key!r} is not a tuned parameter of the "
                f"controller (those are: {', '.join(own) or 'none'})"
            )
        raw.setdefault("controller", {})[key] = value
    return raw


def airframe_hash(raw: dict) -> str:
    """A short hash of a validated config's ``[plant]`` and ``[actuator]``: the airframe a gains
    file was tuned on (``[meta] airframe_hash``)."""
    import hashlib
    import json

    text = json.dumps({k: raw[k] for k in ("plant", "actuator")}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def _check_controller(meta: dict, kind: str, path) -> None:
    if "controller" in meta and meta["controller"] != kind:
        raise ConfigError(
            f"gains file {str(path)!r}: tuned for controller {meta['controller']!r}, "
            f"the config's controller.kind is {kind!r}"
        )


def check_gains_meta(raw: dict, path, strict: bool = False) -> None:
    """A gains file's ``[meta]`` against the validated config it was applied to: another
    controller kind is a :class:`ConfigError` naming both; another airframe (``airframe_hash``) a
    warning on stderr, or with ``strict`` an error. A file without them (older runs) passes."""
    meta = read_toml(path, "gains file").get("meta", {})
    _check_controller(meta, _kind(raw, "controller"), path)
    if "airframe_hash" in meta and meta["airframe_hash"] != airframe_hash(raw):
        msg = (
            f"gains file {str(path)!r}: tuned on airframe {meta.get('airframe', '?')!r} "
            f"({meta['airframe_hash']}), the config's [plant] and [actuator] differ ({airframe_hash(raw)})"
        )
        if strict:
            raise ConfigError(msg)
        print(f"warning: {msg}", file=sys.stderr)


def packaged_controller_file(preset: str | None, kind: str) -> Path | Traversable | None:
    """The airframe's own controller of kind ``kind`` (a ``[controller]`` and a ``[gains]``
    table): for a packaged preset ``presets/controllers/<preset>-<kind>.toml``, for a config file
    ``<stem>-<kind>.toml`` beside it (``jaxsmc airframe init`` writes one); None if there is none."""
    if preset is None:
        return None
    if preset.endswith(".toml") or "/" in preset:
        f = Path(preset).with_name(f"{Path(preset).stem}-{kind}.toml")
        return f if f.is_file() else None
    t = resources.files("jaxsmc").joinpath("presets", "controllers", f"{preset}-{kind}.toml")
    return t if t.is_file() else None


def packaged_controller(raw: dict, preset: str | None, own_kind: str, quiet: bool = False) -> dict:
    """``raw``, whose controller kind an override changed from ``own_kind``, with the airframe's
    packaged controller of that kind (its settings and tuned gains) when there is one, said once
    on the console (unless ``quiet``); without one, a note that the kind's default gains are the
    paper airframe's."""
    kind = _kind(raw, "controller")
    f = packaged_controller_file(preset, kind)
    say = (lambda note: None) if quiet else _say_once
    if f is None:
        if preset != "paper":
            say(
                f"note: controller.kind = {kind!r}: its default gains (the paper airframe's); this airframe "
                f"has no {kind} file of its own (NAME-{kind}.toml beside it): tune them or give --gains"
            )
        return raw
    data = tomllib.loads(f.read_text())
    raw = copy.deepcopy(raw)
    raw["controller"] = dict(data["controller"])
    raw["gains"] = dict(data["gains"])
    say(f"note: controller.kind = {kind!r} on {preset!r}: its own settings and gains ({f.name})")
    return raw


__all__ = [
    "airframe_hash",
    "apply_gains_file",
    "check_gains_meta",
    "packaged_controller",
    "packaged_controller_file",
]
