"""Schema of configuration fields: what a value may be, checked on load with a message that names
the dotted field and the allowed range. Shared by the config, the gains of every controller and the
plug-ins' own fields."""

from __future__ import annotations

import dataclasses
import difflib
import math


class ConfigError(ValueError):
    """A configuration value is wrong; the message names the dotted field and the allowed range."""


@dataclasses.dataclass(frozen=True)
class Field:
    """Schema of one field: ``kind`` is 'real', 'int', 'bool', 'str' (one of ``choices``), 'text'
    (any string), 'vec' (with ``length``), or 'list' / 'table' (a list or a table whose items a
    rule of the config that has it checks); range bounds ``lo``/``hi`` (``None`` = unbounded),
    open or closed."""

    kind: str
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    length: int = 1
    choices: tuple[str, ...] = ()

    def describe(self) -> str:
        if self.kind == "str":
            return "one of " + ", ".join(self.choices)
        if self.kind in ("text", "list", "table"):
            return {"text": "a string", "list": "a list", "table": "a table"}[self.kind]
        if self.kind == "bool":
            return "true or false"
        lo = "-inf" if self.lo is None else f"{self.lo:g}"
        hi = "inf" if self.hi is None else f"{self.hi:g}"
        left = "(" if self.lo_open or self.lo is None else "["
        right = ")" if self.hi_open or self.hi is None else "]"
        rng = f"{left}{lo}, {hi}{right}"
        if self.kind == "int":
            return f"a whole number in {rng}"
        return f"{self.length} numbers in {rng}" if self.kind == "vec" else f"a number in {rng}"


def pos(length=None):
    return Field("vec", 0.0, None, True, length=length) if length else Field("real", 0.0, None, True)


def nonneg(length=None):
    return Field("vec", 0.0, length=length) if length else Field("real", 0.0)


def any_real(length=None):
    return Field("vec", length=length) if length else Field("real")


UNIT6 = Field("vec", 0.0, 1.0, True, True, length=6)
"""Six numbers in the open interval (0, 1): the exponents of the sliding-mode laws."""


def did_you_mean(word: str, known) -> str:
    """`` (did you mean 'x'?)`` for the closest of ``known`` to a misspelt ``word``, or ``""``."""
    near = difflib.get_close_matches(word, list(known), n=1)
    return f" (did you mean {near[0]!r}?)" if near else ""


def freeze(value):
    """A checked value as a frozen one: lists become tuples (recursively), tables stay tables."""
    if isinstance(value, (tuple, list)):
        return tuple(freeze(x) for x in value)
    if isinstance(value, dict):
        return {k: freeze(x) for k, x in value.items()}
    return value


def thaw(value):
    """The TOML form of a frozen value: tuples back to lists (recursively)."""
    if isinstance(value, (tuple, list)):
        return [thaw(x) for x in value]
    if isinstance(value, dict):
        return {k: thaw(x) for k, x in value.items()}
    return value


_CONTAINERS = {"text": str, "list": list, "table": dict}


def check_value(name: str, spec: Field, value):
    """Type-, length- and range-check one value; returns it normalised (float, str or list)."""
    if spec.kind in _CONTAINERS:
        if not isinstance(value, _CONTAINERS[spec.kind]):
            raise ConfigError(f"{name}: expected {spec.describe()}, got {value!r}")
        return value
    if spec.kind == "str":
        if not isinstance(value, str) or value not in spec.choices:
            raise ConfigError(f"{name}: expected {spec.describe()}, got {value!r}")
        return value
    if spec.kind == "bool":
        if not isinstance(value, bool):
            raise ConfigError(f"{name}: expected {spec.describe()}, got {value!r}")
        return value
    if isinstance(value, bool):
        raise ConfigError(f"{name}: expected {spec.describe()}, got a boolean")
    if spec.kind == "int" and not (
        isinstance(value, int) or (isinstance(value, float) and value.is_integer())
    ):
        raise ConfigError(f"{name}: expected {spec.describe()}, got {value!r}")
    if spec.kind == "vec":
        if isinstance(value, (int, float)):
            value = [value] * spec.length  # a scalar sets every channel
        if not isinstance(value, (list, tuple)) or len(value) != spec.length:
            got = f"{len(value)} values" if isinstance(value, (list, tuple)) else repr(value)
            raise ConfigError(f"{name}: expected {spec.length} values, got {got}")
        items = list(value)
    elif isinstance(value, (int, float)):
        items = [value]
    else:
        raise ConfigError(f"{name}: expected {spec.describe()}, got {value!r}")
    out = []
    for i, v in enumerate(items):
        where = f"{name}[{i}]" if spec.kind == "vec" else name
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ConfigError(f"{where}: expected a number, got {v!r}")
        v = float(v)
        if not math.isfinite(v):
            raise ConfigError(f"{where}: must be finite, got {v}")
        if spec.lo is not None and (v < spec.lo or (spec.lo_open and v == spec.lo)):
            raise ConfigError(f"{where}: {v:g} is out of range; expected {spec.describe()}")
        if spec.hi is not None and (v > spec.hi or (spec.hi_open and v == spec.hi)):
            raise ConfigError(f"{where}: {v:g} is out of range; expected {spec.describe()}")
        out.append(v)
    if spec.kind == "int":
        return int(out[0])
    return out if spec.kind == "vec" else out[0]
