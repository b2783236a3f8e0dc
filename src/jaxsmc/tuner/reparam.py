r"""Bounded reparameterisation of the tuned gains.

Each tuned parameter (a 6-vector gain, one value per channel, or one of the controller's own
parameters, such as the scalar ``wn``) is kept strictly inside its bounds ``[lo, hi]`` by
optimising an unconstrained :math:`u`:

* positive gains (``log``): :math:`p = \exp\!\big(\ln lo + (\ln hi - \ln lo)\,\sigma(u)\big)`,
  a sigmoid in log space, so steps are relative changes;
* exponents (``sigmoid``: γ1, γ2 and the TSMC λ, which must stay in (0, 1)):
  :math:`p = lo + (hi - lo)\,\sigma(u)`.

What is tunable, each parameter's kind and its default bounds come from the controller's tables
(:func:`jaxsmc.sim.config.tunable_specs`: its gains and its own ``PARAMS``, each a
:class:`~jaxsmc.control.gains.GainSpec`: ``bounds`` None means not tunable; one bounded above is
an exponent): for the sliding-mode cascade, the gains of its laws and the command filter's
``wn``.

:func:`to_u` is the exact inverse on the open interval.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from .._schema import ConfigError
from ..control.smc import SlidingMode


def _smc_specs() -> dict:
    return {**SlidingMode.gain_specs({"surface": "itsmc", "switching": "adaptive_st"}), **SlidingMode.PARAMS}


def tunable(specs: dict | None = None) -> tuple[str, ...]:
    """The tunable names of a table of ``specs`` (default: the sliding-mode cascade's)."""
    specs = _smc_specs() if specs is None else specs
    return tuple(n for n, g in specs.items() if g.bounds is not None)


def default_bounds(specs: dict | None = None) -> dict:
    specs = _smc_specs() if specs is None else specs
    return {n: g.bounds for n, g in specs.items() if g.bounds is not None}


def exponents(specs: dict | None = None) -> tuple[str, ...]:
    specs = _smc_specs() if specs is None else specs
    return tuple(n for n, g in specs.items() if g.exponent)


EXPONENTS = exponents()
TUNABLE = tunable()
DEFAULT_BOUNDS = default_bounds()


@dataclasses.dataclass(frozen=True)
class Param:
    name: str
    lo: float
    hi: float
    kind: str = "log"  # "log" (a positive gain) or "sigmoid" (an exponent in (0, 1))


def make_params(names, bounds: dict | None = None, specs: dict | None = None) -> tuple[Param, ...]:
    """Validated parameter list for the gain table ``specs`` (default: the sliding-mode
    cascade's): known tunable names, ``lo < hi``, exponents inside (0, 1), positive gains with
    ``lo > 0``."""
    bounds = dict(bounds or {})
    allowed, defaults, expo = tunable(specs), default_bounds(specs), exponents(specs)
    out = []
    if not names:
        raise ConfigError("tune.params: name at least one parameter to tune")
    for n in names:
        if n not in allowed:
            raise ConfigError(f"tune.params: {n!r} is not a tunable gain; tunable: {', '.join(allowed)}")
    for n in bounds:
        if n not in names:
            raise ConfigError(f"tune.bounds.{n}: {n!r} is not among tune.params")
    for n in names:
        b = bounds.get(n, defaults[n])
        if not (
            isinstance(b, (list, tuple))
            and len(b) == 2
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in b)
        ):
            raise ConfigError(f"tune.bounds.{n}: expected [low, high], got {b!r}")
        lo, hi = float(b[0]), float(b[1])
        if not (np.isfinite(lo) and np.isfinite(hi)) or lo >= hi:
            raise ConfigError(f"tune.bounds.{n}: low {lo:g} must be below high {hi:g}")
        if n in expo and not (0.0 < lo and hi < 1.0):
            raise ConfigError(f"tune.bounds.{n}: the exponent must stay in (0, 1), got [{lo:g}, {hi:g}]")
        if n not in expo and lo <= 0:
            raise ConfigError(f"tune.bounds.{n}: the gain must stay positive, got low {lo:g}")
        out.append(Param(n, lo, hi, "sigmoid" if n in expo else "log"))
    return tuple(out)


def from_u(u, p: Param):
    """Unconstrained → bounded value (same shape)."""
    s = jax.nn.sigmoid(u)
    if p.kind == "sigmoid":
        v = p.lo + (p.hi - p.lo) * s
    else:
        v = jnp.exp(np.log(p.lo) + (np.log(p.hi) - np.log(p.lo)) * s)
    return jnp.clip(v, p.lo, p.hi)  # exp(log lo) may round a hair below lo


def to_u(v, p: Param):
    """Bounded value → unconstrained; values must lie strictly inside the bounds."""
    v = np.asarray(v, np.float64)
    if np.any(v <= p.lo) or np.any(v >= p.hi):
        raise ConfigError(
            f"tune.bounds.{p.name}: the starting value {v.tolist()} must lie strictly "
            f"inside [{p.lo:g}, {p.hi:g}]"
        )
    if p.kind == "sigmoid":
        s = (v - p.lo) / (p.hi - p.lo)
    else:
        s = (np.log(v) - np.log(p.lo)) / (np.log(p.hi) - np.log(p.lo))
    return np.log(s) - np.log1p(-s)


def values(u: dict, params) -> dict:
    return {p.name: from_u(u[p.name], p) for p in params}


FIELDS = ("gains", "controller_leaves")  # the config fields that :func:`apply` sets


def apply(cfg, params, u: dict):
    """``cfg`` with the tuned parameters set from ``u`` (others unchanged): gains in
    ``cfg.gains``, the controller's own parameters in ``cfg.controller_leaves``."""
    vals = values(u, params)
    gains = {k: v.astype(cfg.x0.dtype) for k, v in vals.items() if k in cfg.gains}
    cfg = dataclasses.replace(cfg, gains=cfg.gains.replace(**gains))
    own = {k: v for k, v in vals.items() if k not in cfg.gains}
    if own:
        leaves = cfg.controller_leaves
        leaves = dataclasses.replace(
            leaves, **{k: v.astype(getattr(leaves, k).dtype) for k, v in own.items()}
        )
        cfg = dataclasses.replace(cfg, controller_leaves=leaves)
    return cfg


def current(cfg, name: str):
    """The value of the tunable parameter ``name`` in ``cfg``."""
    return cfg.gains[name] if name in cfg.gains else getattr(cfg.controller_leaves, name)


def initial_u(cfg, params) -> dict:
    """``u`` of the config's current values (the paper gains for the paper preset)."""
    return {p.name: jnp.asarray(to_u(current(cfg, p.name), p), cfg.x0.dtype) for p in params}
