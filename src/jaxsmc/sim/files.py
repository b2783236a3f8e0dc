"""Reading TOML: the packaged presets (:func:`preset_names`, :func:`read_preset`), a file
(:func:`read_toml`, an error naming the file and what it is for) and one ``--set`` value
(:func:`parse_value`)."""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path

from .._schema import ConfigError


def preset_names() -> list[str]:
    return sorted(
        p.name[:-5]
        for p in resources.files("jaxsmc").joinpath("presets").iterdir()
        if p.name.endswith(".toml")
    )


def read_preset(name: str) -> dict:
    """The raw dict of the packaged preset ``name`` (``paper``, ...), not yet validated."""
    names = preset_names()
    if name not in names:
        raise ConfigError(f"unknown preset {name!r}; available: {', '.join(names)}")
    return tomllib.loads(resources.files("jaxsmc").joinpath("presets", f"{name}.toml").read_text())


def read_toml(path: str | Path, what: str = "file") -> dict:
    try:
        return tomllib.loads(Path(path).read_text())
    except FileNotFoundError:
        raise ConfigError(f"{what} {str(path)!r} does not exist") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise ConfigError(f"{what} {str(path)!r} is not valid TOML: {err}") from None


def parse_value(text: str):
    """Parse the right-hand side of ``--set KEY=VALUE`` as TOML (numbers, arrays, quoted strings);
    a bare word is a string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        if text and all(ch.isalnum() or ch in "_-." for ch in text):
            return text
        raise ConfigError(f"cannot parse value {text!r}") from None
