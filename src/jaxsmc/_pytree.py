"""Frozen dataclasses registered as JAX pytrees, and the ``shard_map`` varying-axes cast of a pytree.

Fields listed in ``static`` are metadata (part of the treedef, hashed by ``jit``); all other fields
are leaves that can be traced, batched and differentiated.
"""

from __future__ import annotations

import dataclasses
from typing import TypeAlias, dataclass_transform

import jax
import numpy as np

Array: TypeAlias = jax.Array | np.ndarray
"""A leaf of a parameter pytree: a NumPy array where a config is built (:func:`jaxsmc.build`), a
``jax.Array`` or a tracer under ``jit``."""


@dataclass_transform(frozen_default=True)
def pytree_dataclass(cls=None, *, static: tuple[str, ...] = ()):
    """Make ``cls`` a frozen dataclass and register it with ``jax.tree_util.register_dataclass``."""

    def wrap(c):
        c = dataclasses.dataclass(frozen=True)(c)
        names = [f.name for f in dataclasses.fields(c)]
        unknown = set(static) - set(names)
        if unknown:
            raise TypeError(f"static fields {sorted(unknown)} are not fields of {c.__name__}")
        data = [n for n in names if n not in static]
        return jax.tree_util.register_dataclass(c, data_fields=data, meta_fields=list(static))

    return wrap if cls is None else wrap(cls)
