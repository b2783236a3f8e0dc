"""Configs that extend a base: ``extends = "crazyflie"`` (a packaged preset) or ``extends =
"other.toml"`` (a file, relative to the one that names it) at the top of a config file, and the
file gives only what differs.

Merging is per key within a section: a key the file sets replaces the base's; a section whose
``kind`` the file changes (``plant``, ``controller``, ``actuator``, ``reference``) starts from
nothing but the file's keys (and the schema's defaults), as ``--set SECTION.kind=...`` does, and a
new ``controller.kind`` drops the base's ``[gains]``. :func:`resolve` also returns where each value
came from, for ``jaxsmc show-config``.
"""

from __future__ import annotations

import copy
from pathlib import Path

from .._schema import ConfigError

KINDED = ("plant", "controller", "actuator", "reference")


def _read(source: str, parent: Path | None) -> tuple[dict, str, Path | None]:
    """The raw dict of a preset name or a file path (relative to ``parent``), its label and its
    directory (None for a preset)."""
    from .files import preset_names, read_preset, read_toml

    looks_like_file = source.endswith(".toml") or "/" in source
    if not looks_like_file and source in preset_names():
        return read_preset(source), f"preset {source}", None
    path = Path(source) if parent is None or Path(source).is_absolute() else parent / source
    if not looks_like_file and not path.exists():
        read_preset(source)  # the unknown-preset error, with the list of presets
    return read_toml(path, "config file"), str(path), path.resolve().parent


def resolve(source: str, parent: Path | None = None, _chain: tuple = ()) -> tuple[dict, dict]:
    """``(raw, sources)``: the config ``source`` (a preset name or a file) with its bases merged
    in, and ``sources[(section, key)]``, the label of the preset or file each value came from.

    Raises:
        ConfigError: a base that does not exist, or a cycle of bases (naming the chain).
    """
    raw, label, here = _read(source, parent)
    key = label if here is None else str((here / Path(label).name).resolve())
    if key in _chain:
        names = " -> ".join([*_chain, key])
        raise ConfigError(f"config {label!r}: extends forms a cycle ({names})")
    raw = copy.deepcopy(raw)
    base = raw.pop("extends", None)
    if base is None:
        return raw, {(s, k): label for s, t in raw.items() if isinstance(t, dict) for k in t}
    if not isinstance(base, str) or not base:
        raise ConfigError(f"config {label!r}: extends must name a preset or a file, got {base!r}")
    try:
        merged, sources = resolve(base, here, (*_chain, key))
    except ConfigError as err:
        if "extends" in str(err):
            raise
        raise ConfigError(f"config {label!r}: extends {base!r}: {err}") from None
    for section, table in raw.items():
        if not isinstance(table, dict):
            raise ConfigError(f"config {label!r}: {section!r} must be a table")
        old = merged.get(section, {})
        if section in KINDED and "kind" in table and table["kind"] != old.get("kind"):
            sources = {sk: v for sk, v in sources.items() if sk[0] != section}
            old = {}
            if section == "controller":
                merged["gains"] = {}
                sources = {sk: v for sk, v in sources.items() if sk[0] != "gains"}
        merged[section] = {**old, **table}
        sources.update({(section, k): label for k in table})
    return merged, sources
