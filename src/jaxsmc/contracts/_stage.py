"""What every stage contract shares: :class:`Stage`, the :func:`required` marker, the check
:func:`missing` and eq. (1)'s state layout :data:`EQ1_LAYOUT`."""

from __future__ import annotations

import inspect
from typing import ClassVar

EQ1_LAYOUT = ("x", "vx", "y", "vy", "z", "vz", "phi", "dphi", "theta", "dtheta", "psi", "dpsi")
"""Eq. (1)'s state layout, positions and Euler angles each followed by its rate: the layout of
the scenario families' start offsets (:meth:`Plant.offset_start`)."""


def required(f):
    """Mark a base-class method as one every stage of the kind must define."""
    f.__jaxsmc_required__ = True
    return f


def _is_placeholder(value) -> bool:
    func = value.__func__ if isinstance(value, (staticmethod, classmethod)) else value
    if isinstance(func, property):
        func = func.fget
    return getattr(func, "__jaxsmc_required__", False)


class Stage:
    """What every stage has: a ``name`` (an identifier, the key of its registry table and of
    ``kind = "..."`` in a config) and the members its kind requires (``REQUIRED``)."""

    name: ClassVar[str]
    REQUIRED: ClassVar[tuple[str, ...]] = ("name",)


def missing(obj, base: type[Stage]) -> list[str]:
    """The members of ``REQUIRED`` that ``obj`` (an instance of ``base``) leaves undefined: an
    attribute it has not set, or a method it has not overridden."""
    out = []
    for name in base.REQUIRED:
        value = inspect.getattr_static(obj, name, None)
        if value is None or _is_placeholder(value):
            out.append(name)
    return out
