"""The registries of plug-in stages: sliding surfaces, switching laws, controllers, plants,
actuators and disturbance kinds, each filled by one registration call.

A plug-in is an instance (usually of a small frozen dataclass) of a class that derives from the
contract of its kind (:data:`BASES`, :mod:`jaxsmc.contracts`) and defines what that contract
requires; registering checks both and names what is missing. The
built-in stages register themselves when their module is imported; plug-ins of installed packages
are found through the entry-point groups ``jaxsmc.surfaces``, ``jaxsmc.switching``,
``jaxsmc.controllers``, ``jaxsmc.plants``, ``jaxsmc.actuators`` and ``jaxsmc.disturbances``
(:func:`load_entry_points`: each entry point names a module, or a callable that registers), and
a file of Python code through :func:`load_plugin_file` (``--plugin FILE.py`` on the command
line).

Example, a surface with a gain of its own (``docs/architecture.md`` has the whole file)::

    from jaxsmc import registry
    from jaxsmc.contracts import Surface
    from jaxsmc.control.gains import GainSpec
    from jaxsmc._schema import pos

    class Quadratic(Surface):
        name = "quadratic"
        GAINS = {"kappa": GainSpec(pos(6), bounds=(0.1, 100.0), default=1.0, doc="slope")}
        def init(self, e, de, gains): return ()
        def __call__(self, e, de, state, gains, ops): ...

    registry.register_surface(Quadratic())
"""

from __future__ import annotations

import importlib.util
import inspect
import sys
import types
from importlib import metadata
from pathlib import Path
from typing import Any

from . import contracts
from ._schema import ConfigError

SURFACES: dict = {}
SWITCHING: dict = {}
CONTROLLERS: dict = {}
PLANTS: dict = {}
ACTUATORS: dict = {}
DISTURBANCES: dict = {}

_TABLES = {
    "surface": SURFACES,
    "switching": SWITCHING,
    "controller": CONTROLLERS,
    "plant": PLANTS,
    "actuator": ACTUATORS,
    "disturbance": DISTURBANCES,
}

BASES: dict[str, type[contracts.Stage]] = {
    "surface": contracts.Surface,
    "switching": contracts.SwitchingLaw,
    "controller": contracts.Controller,
    "plant": contracts.Plant,
    "actuator": contracts.Actuator,
    "disturbance": contracts.DisturbanceKind,
}
"""The contract (:mod:`jaxsmc.contracts`) each kind of plug-in derives from."""

REQUIRED: dict[str, tuple[str, ...]] = {kind: base.REQUIRED for kind, base in BASES.items()}
"""What each kind of plug-in must define itself (the rest has its base class's defaults)."""

ENTRY_POINT_GROUPS = {
    "surface": "jaxsmc.surfaces",
    "switching": "jaxsmc.switching",
    "controller": "jaxsmc.controllers",
    "plant": "jaxsmc.plants",
    "actuator": "jaxsmc.actuators",
    "disturbance": "jaxsmc.disturbances",
}


class PluginError(ConfigError):
    """A plug-in does not meet its interface, or could not be loaded; the message names it."""


def _label(obj) -> str:
    name = inspect.getattr_static(obj, "name", None)
    return name if isinstance(name, str) else type(obj).__name__


def register(kind: str, obj: Any, *, replace: bool = False):
    """Check ``obj`` against the interface of ``kind`` (``surface``, ``switching``,
    ``controller``, ``plant``, ``actuator``, ``disturbance``) and register it under ``obj.name``;
    returns ``obj``.

    Raises:
        PluginError: a missing method or attribute, a malformed gain table, or a name already
            taken (unless ``replace``).
    """
    if kind not in _TABLES:
        raise PluginError(f"unknown plug-in kind {kind!r}; kinds: {', '.join(_TABLES)}")
    base = BASES[kind]
    if not isinstance(obj, base):
        raise PluginError(
            f"{kind} plug-in {_label(obj)!r} ({type(obj).__name__}) must derive from "
            f"jaxsmc.contracts.{base.__name__}"
        )
    missing = contracts.missing(obj, base)
    if missing:
        raise PluginError(
            f"{kind} plug-in {_label(obj)!r} lacks {', '.join(missing)} "
            f"(a {kind} defines {', '.join(base.REQUIRED)}; jaxsmc.contracts.{base.__name__})"
        )
    name = obj.name
    if not isinstance(name, str) or not name.isidentifier():
        raise PluginError(f"{kind} plug-in {type(obj).__name__}: name must be an identifier, got {name!r}")
    if kind in ("surface", "switching"):
        _check_gains(kind, obj)
    if isinstance(obj, contracts.Plant) and len(obj.tracked) != 6:
        raise PluginError(
            f"plant plug-in {name!r}: tracked must name 6 state rows "
            f"(x, y, z, phi, theta, psi), got {len(obj.tracked)}"
        )
    table = _TABLES[kind]
    if name in table and table[name] is not obj and not replace:
        raise PluginError(f"{kind} plug-in {name!r} is already registered ({type(table[name]).__name__})")
    table[name] = obj
    return obj


def _malformed(spec) -> str | None:
    """What is wrong with a :class:`~jaxsmc.control.gains.GainSpec` (None if nothing): its field
    a schema :class:`~jaxsmc._schema.Field`, its bounds None or ``(lo, hi)`` with finite
    ``lo < hi``, its default None or a value the field takes."""
    import math

    from ._schema import ConfigError, Field, check_value

    if not isinstance(spec.field, Field):
        return f"field must be a jaxsmc._schema.Field, got {spec.field!r}"
    b = spec.bounds
    if b is not None:
        ok = isinstance(b, (tuple, list)) and len(b) == 2
        ok = ok and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in b
        )
        if not ok or not b[0] < b[1]:
            return f"bounds must be None or (lo, hi) with finite lo < hi, got {b!r}"
    if spec.default is not None:
        try:
            check_value("default", spec.field, spec.default)
        except ConfigError as err:
            return str(err)
    return None


def _check_gains(kind, obj):
    from .control.gains import GainSpec

    gains = obj.GAINS
    if not isinstance(gains, dict) or not all(isinstance(v, GainSpec) for v in gains.values()):
        raise PluginError(f"{kind} plug-in {obj.name!r}: GAINS must map gain names to GainSpec")
    for g, spec in gains.items():
        if (why := _malformed(spec)) is not None:
            raise PluginError(f"{kind} plug-in {obj.name!r}: gain {g!r}: {why}")
    # every surface's gains sit in one table with the selected law's, so a name must be new; a
    # switching law may share a gain of another law, the same GainSpec (only one law is selected)
    taken = {g: o for t in (SURFACES, SWITCHING) for o in t.values() if o.name != obj.name for g in o.GAINS}
    clash = [
        g
        for g in gains
        if g in taken
        and not (
            kind == "switching"
            and any(taken[g] is o for o in SWITCHING.values())
            and taken[g].GAINS[g] is gains[g]
        )
    ]
    if clash:
        raise PluginError(
            f"{kind} plug-in {obj.name!r}: gain {clash[0]!r} is already a gain of "
            f"{taken[clash[0]].name!r}; choose another name"
        )


def register_surface(obj, **kw):
    """Register a sliding surface (see :mod:`jaxsmc.control.surfaces`)."""
    return register("surface", obj, **kw)


def register_switching(obj, **kw):
    """Register a switching law (see :mod:`jaxsmc.control.switching`)."""
    return register("switching", obj, **kw)


def register_controller(obj, **kw):
    """Register a controller family (see :mod:`jaxsmc.control.base`)."""
    return register("controller", obj, **kw)


def register_plant(obj, **kw):
    """Register a plant (see :mod:`jaxsmc.dynamics.plant`)."""
    return register("plant", obj, **kw)


def register_actuator(obj, **kw):
    """Register an actuator (see :mod:`jaxsmc.dynamics.actuators`)."""
    return register("actuator", obj, **kw)


def register_disturbance(obj, **kw):
    """Register a kind of ``[disturbance]`` section (see :mod:`jaxsmc.dynamics.disturbances`)."""
    return register("disturbance", obj, **kw)


def lookup(kind: str, name: str):
    """The registered plug-in ``name`` of ``kind``; a :class:`PluginError` lists the known ones."""
    table = _TABLES[kind]
    if name not in table:
        raise PluginError(f"unknown {kind} {name!r}; registered: {', '.join(table)}")
    return table[name]


_LOADED_ENTRY_POINTS = False


def load_entry_points() -> list[str]:
    """Import the plug-ins that installed packages declare in the entry-point groups
    (:data:`ENTRY_POINT_GROUPS`), once; returns what was loaded. An entry point that fails names
    the distribution it came from."""
    global _LOADED_ENTRY_POINTS
    if _LOADED_ENTRY_POINTS:
        return []
    _LOADED_ENTRY_POINTS = True
    loaded = []
    for kind, group in ENTRY_POINT_GROUPS.items():
        for ep in metadata.entry_points(group=group):
            dist = ep.dist.name if ep.dist is not None else "an unknown distribution"
            try:
                obj = ep.load()
                # a module registers on import; a function or class is called (a registration
                # function returns None, a class gives the instance); an instance is registered
                if inspect.isfunction(obj) or isinstance(obj, type):
                    obj = obj()
                if obj is not None and not isinstance(obj, types.ModuleType):
                    register(kind, obj, replace=True)
            except PluginError:
                raise
            except Exception as err:  # noqa: BLE001 - any import error of a third-party plug-in
                raise PluginError(
                    f"entry point {ep.name!r} ({group}) of package {dist!r} failed "
                    f"to load: {type(err).__name__}: {err}"
                ) from None
            loaded.append(f"{group}:{ep.name}")
    return loaded


def load_plugin_file(path: str | Path):
    """Execute a Python file that registers plug-ins (``--plugin FILE.py``); returns its module."""
    path = Path(path)
    if not path.is_file():
        raise PluginError(f"--plugin {str(path)!r}: no such file")
    name = f"jaxsmc_plugin_{path.stem}"
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise PluginError(f"--plugin {str(path)!r}: not a Python file")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except PluginError:
        raise
    except Exception as err:  # noqa: BLE001 - any error of user code, in one line
        del sys.modules[name]
        raise PluginError(f"--plugin {str(path)!r} failed: {type(err).__name__}: {err}") from None
    return module
