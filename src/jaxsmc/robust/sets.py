r"""The bounded disturbance set of an attack (:class:`DisturbanceSet`), its points
(:class:`Point`), the projection onto it and the closed-loop config of a batch of points.

Per channel :math:`i \in (x, y, z, \phi, \theta, \psi)` (m/s², rad/s²) a point is K sinusoids and
J ramp steps,

.. math::
    d_i(t) = \sum_{k=1}^{K} a_{ik}\sin(\omega_{ik} t + \varphi_{ik})
           + \sum_{j=1}^{J} s_{ij}\,\mathrm{clip}\!\Big(\frac{t - t_{ij}}{\tau}, 0, 1\Big),

with :math:`a_{ik} \ge 0`, :math:`\omega_{ik} \in [\omega_{lo}, \omega_{hi}]`,
:math:`t_{ij} \in [t_{lo}, t_{hi}]`, and the bounds of Assumption 2 enforced through

.. math::
    \sum_k a_{ik} + \sum_j |s_{ij}| \le D_i, \qquad
    \sum_k a_{ik}\,\omega_{ik} + \sum_j |s_{ij}|/\tau \le D'_i,

which imply :math:`|d_i(t)| \le D_i` and :math:`|\dot d_i(t)| \le D'_i` for every t (triangle
inequality). A step has an infinite derivative, so a step of this set is a linear ramp of rise
time :math:`\tau` (``rise``, s; default :math:`\max_i D_i/D'_i`, the time a full-size step takes
at the rate bound): the ramp is the fastest change that respects :math:`D'`, and its slope is
differentiable in :math:`t_{ij}` and :math:`s_{ij}`.

Besides the disturbance, a point holds the model mismatch (relative :math:`\delta` of mass,
inertias and drags, each in its range; the controller keeps the nominal model), offsets of the
initial state (position m, times the config's ``[scale] length``, velocity m/s, angle rad, rate
rad/s, each in its range; from ``sim.x0``, or with ``initial.rest`` from a start at rest at the
reference's starting point, as the ``rest`` scenario family starts) and the standard
deviation of the measurement noise per group (position, velocity, angle, rate; in
:math:`[0, \sigma_{max}]`; its stream is fixed by the point's ``seed``). A set with an
``[airframe]`` table also searches the airframe uncertainty of the scenario family of that name
(:mod:`jaxsmc.batch.scenarios`: motor time constants up and down, thrust and torque coefficients,
mass, inertia, arm, thrust limits, drag, sensing delay, each in its range, with the family's
defaults for the keys it leaves out; the controller keeps the nominal airframe); it composes with
``[model]``'s mismatch, which an airframe set usually sets to zero.

:func:`project` maps any point into the set: every coordinate clipped into its box, phases wrapped
into :math:`[0, 2\pi)`, then per channel the amplitudes and step sizes scaled by
:math:`\min(1, D_i/\Sigma_i, D'_i/\Sigma'_i)` (a radial retraction onto the two constraints; the
Euclidean projection onto their intersection has no closed form).
"""

from __future__ import annotations

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from .._pytree import Array, pytree_dataclass
from ..batch import scenarios as S
from ..dynamics import disturbances as D
from ..sim.built import Config

CHANNELS = ("x", "y", "z", "phi", "theta", "psi")
OFFSET_GROUPS = ("position", "velocity", "angle", "rate")
FLOATS = (
    "amp",
    "omega",
    "phase",
    "step_time",
    "step_size",
    "mass",
    "inertia",
    "drag",
    "offset",
    "noise",
    "airframe",
)
"""The coordinates of a point that an attack moves (``seed`` is fixed)."""
AIRFRAME_SIZES = {"inertia": 3, "drag": 6}
"""Coordinates of an airframe key (the others have one)."""

TWO_PI = 2.0 * math.pi


@dataclasses.dataclass(frozen=True)
class DisturbanceSet:
    """The bounds of an attack (static: hashed into the compiled programs).

    K, J: sinusoids and ramp steps per channel; D, D_rate: :math:`D_i` and :math:`D'_i` per channel
    (6-tuples); omega, step_time: ranges of the angular frequencies (rad/s) and step times (s);
    rise: the ramp's rise time :math:`\\tau` (s); mass, inertia, drag: ranges of the relative
    mismatch; position, velocity, angle, rate: ranges of the initial offsets; noise: the largest
    noise standard deviation per group (position, velocity, angle, rate); airframe: the ranges of
    the airframe family's keys, in its order (empty: the airframe is the config's); rest: the
    offsets are from a start at rest, level, at the reference's starting point (the ``rest``
    family's start) instead of ``sim.x0``.
    """

    K: int = 3
    J: int = 1
    D: tuple = (1.0,) * 6
    D_rate: tuple = (3.0,) * 6
    omega: tuple = (0.2, 6.0)
    step_time: tuple = (0.5, 4.5)
    rise: float = 0.0  # 0: max_i D_i / D'_i
    mass: tuple = (-0.15, 0.15)
    inertia: tuple = (-0.15, 0.15)
    drag: tuple = (-0.5, 0.5)
    position: tuple = (0.0, 0.0)  # the preset's initial state by default: see docs/robustness.md
    velocity: tuple = (0.0, 0.0)
    angle: tuple = (0.0, 0.0)
    rate: tuple = (0.0, 0.0)
    noise: tuple = (0.0, 0.0, 0.0, 0.0)
    airframe: tuple = ()  # ((key, lo, hi), ...) of every key of the airframe family; () : none
    rest: bool = False  # offsets from a start at rest at the reference's start, not from sim.x0

    @property
    def tau(self) -> float:
        """The ramp's rise time (s)."""
        return self.rise if self.rise > 0 else max(d / r for d, r in zip(self.D, self.D_rate))

    def box(self) -> tuple[dict, dict]:
        """Lower and upper bounds of every coordinate of a point (numpy, shapes without the batch
        axis): amplitudes in :math:`[0, D_i]`, step sizes in :math:`[-D_i, D_i]`, phases in
        :math:`[0, 2\\pi]`, the rest their ranges."""
        K, J = self.K, self.J
        Dc = np.asarray(self.D, np.float64)[:, None]
        full = lambda v, shape: np.broadcast_to(np.asarray(v, np.float64), shape).copy()  # noqa: E731
        off = [getattr(self, g) for g in OFFSET_GROUPS]
        # state order (x, xdot, y, ydot, z, zdot, phi, phidot, ...): position/velocity then angle/rate
        off_lo = np.array([off[0][0], off[1][0]] * 3 + [off[2][0], off[3][0]] * 3)
        off_hi = np.array([off[0][1], off[1][1]] * 3 + [off[2][1], off[3][1]] * 3)
        lo = {
            "amp": full(0.0, (6, K)),
            "omega": full(self.omega[0], (6, K)),
            "phase": full(0.0, (6, K)),
            "step_time": full(self.step_time[0], (6, J)),
            "step_size": np.broadcast_to(-Dc, (6, J)).copy(),
            "mass": full(self.mass[0], ()),
            "inertia": full(self.inertia[0], (3,)),
            "drag": full(self.drag[0], (6,)),
            "offset": off_lo,
            "noise": full(0.0, (4,)),
            "airframe": self._airframe_bounds(1),
        }
        hi = {
            "amp": np.broadcast_to(Dc, (6, K)).copy(),
            "omega": full(self.omega[1], (6, K)),
            "phase": full(TWO_PI, (6, K)),
            "step_time": full(self.step_time[1], (6, J)),
            "step_size": np.broadcast_to(Dc, (6, J)).copy(),
            "mass": full(self.mass[1], ()),
            "inertia": full(self.inertia[1], (3,)),
            "drag": full(self.drag[1], (6,)),
            "offset": off_hi,
            "noise": np.asarray(self.noise, np.float64),
            "airframe": self._airframe_bounds(2),
        }
        return lo, hi

    def _airframe_bounds(self, i: int) -> np.ndarray:
        """Lower (``i`` = 1) or upper (2) bounds of the airframe coordinates, ``(n,)``."""
        return np.asarray(
            [r[i] for r in self.airframe for _ in range(AIRFRAME_SIZES.get(r[0], 1))], np.float64
        ).reshape(-1)

    def airframe_draws(self, a) -> dict:
        """The airframe coordinates ``(n, *batch)`` of a point as the family's draws by key."""
        out, i = {}, 0
        for key, _, _ in self.airframe:
            size = AIRFRAME_SIZES.get(key, 1)
            out[key] = a[i : i + size] if key in AIRFRAME_SIZES else a[i]
            i += size
        return out

    @property
    def airframe_spec(self) -> dict:
        """The airframe ranges as a scenario family table (``{key: [lo, hi]}``)."""
        return {k: [lo, hi] for k, lo, hi in self.airframe}

    def dim(self) -> int:
        """Number of scalar coordinates of one point."""
        return sum(int(np.size(v)) for v in self.box()[0].values())

    def to_toml(self) -> dict:
        extra = {"airframe": self.airframe_spec} if self.airframe else {}
        return {
            "disturbance": {
                "K": self.K,
                "J": self.J,
                "D": list(self.D),
                "D_rate": list(self.D_rate),
                "omega": list(self.omega),
                "step_time": list(self.step_time),
                "rise": self.tau,
            },
            "model": {k: list(getattr(self, k)) for k in ("mass", "inertia", "drag")},
            "initial": {**{k: list(getattr(self, k)) for k in OFFSET_GROUPS}, "rest": self.rest},
            "noise": dict(zip(OFFSET_GROUPS, self.noise)),
            **extra,
        }


@pytree_dataclass
class Point:
    """A batch of points of a :class:`DisturbanceSet`; every leaf has a trailing batch axis B.

    amp, omega, phase ``(6, K, B)``; step_time, step_size ``(6, J, B)``; mass ``(B,)``, inertia
    ``(3, B)``, drag ``(6, B)`` (relative); offset ``(12, B)`` (state order); noise ``(4, B)``;
    airframe ``(n, B)`` (the set's airframe keys in order, inertia and drag per axis; n = 0 without
    an airframe table); seed ``(B,)`` uint32 (the noise stream).
    """

    amp: Array
    omega: Array
    phase: Array
    step_time: Array
    step_size: Array
    mass: Array
    inertia: Array
    drag: Array
    offset: Array
    noise: Array
    airframe: Array
    seed: Array

    @property
    def n(self) -> int:
        return int(self.seed.shape[-1])

    def floats(self) -> dict:
        """The coordinates an attack moves, by name."""
        return {k: getattr(self, k) for k in FLOATS}

    def with_floats(self, f: dict) -> Point:
        return dataclasses.replace(self, **f)


@pytree_dataclass
class Ramps:
    r"""Ramp steps :math:`d_i(t) = \sum_j s_{ij}\,\mathrm{clip}((t - t_{ij})/\tau, 0, 1)`: time,
    size ``(6, J, *batch)`` (s, m/s² or rad/s²), rise :math:`\tau` (s, scalar). Stateless."""

    time: Array
    size: Array
    rise: Array

    def init(self, dtype, batch):
        return ()

    def advance(self, state, k, dt):
        return ()

    def __call__(self, t, state=()):
        return jnp.sum(self.size * jnp.clip((t - self.time) / self.rise, 0.0, 1.0), axis=1)


def _bcast(a, like):
    return jnp.asarray(a, like.dtype).reshape(np.shape(a) + (1,) * (like.ndim - np.ndim(a)))


def project(dset: DisturbanceSet, p: Point) -> Point:
    """The point of the set nearest ``p`` in the sense of the module docstring (clip, wrap,
    radial retraction per channel). Pure; works on traced values."""
    lo, hi = dset.box()
    f = {}
    for k, v in p.floats().items():
        if k == "phase":
            f[k] = jnp.mod(v, TWO_PI)
        else:
            f[k] = jnp.clip(v, _bcast(lo[k], v), _bcast(hi[k], v))
    a, w, s = f["amp"], f["omega"], f["step_size"]
    Dc, Rc = _bcast(np.asarray(dset.D), a[:, 0]), _bcast(np.asarray(dset.D_rate), a[:, 0])
    level = jnp.sum(a, axis=1) + jnp.sum(jnp.abs(s), axis=1)
    slope = jnp.sum(a * w, axis=1) + jnp.sum(jnp.abs(s), axis=1) / dset.tau
    fi = jnp.finfo(a.dtype)
    # a few ulps inside, so that rounding never puts a scaled point outside
    ratio = jnp.minimum(Dc / jnp.maximum(level, fi.tiny), Rc / jnp.maximum(slope, fi.tiny)) * (1 - 8 * fi.eps)
    scale = jnp.minimum(1.0, ratio)
    f["amp"], f["step_size"] = a * scale[:, None], s * scale[:, None]
    return p.with_floats(f)


def bounds_of(dset: DisturbanceSet, p: Point) -> dict:
    r"""Per channel the bounds a point reaches, numpy ``(6, B)``: ``level``
    :math:`\sum_k a_{ik} + \sum_j |s_{ij}|` (:math:`\ge \max_t |d_i|`) and ``slope``
    :math:`\sum_k a_{ik}\omega_{ik} + \sum_j |s_{ij}|/\tau` (:math:`\ge \sup_t |\dot d_i|`)."""
    a, w, s = (np.asarray(getattr(p, k), np.float64) for k in ("amp", "omega", "step_size"))
    return {
        "level": a.sum(1) + np.abs(s).sum(1),
        "slope": (a * w).sum(1) + np.abs(s).sum(1) / dset.tau,
    }


def sample(dset: DisturbanceSet, key, n: int, dtype=jnp.float32) -> Point:
    """``n`` points drawn uniformly in the box of every coordinate, then :func:`project`-ed (so
    most lie on the boundary of the amplitude constraints, where worst cases are)."""
    lo, hi = dset.box()
    keys = jax.random.split(key, len(FLOATS) + 1)
    f = {
        k: jax.random.uniform(kk, np.shape(lo[k]) + (n,), dtype)
        * jnp.asarray(hi[k] - lo[k], dtype)[..., None]
        + jnp.asarray(lo[k], dtype)[..., None]
        for k, kk in zip(FLOATS, keys[:-1])
    }
    seed = jax.random.bits(keys[-1], (n,), jnp.uint32)
    return project(dset, Point(**f, seed=seed))


def to_unit(dset: DisturbanceSet, p: Point) -> np.ndarray:
    """The coordinates of ``p`` scaled into :math:`[0, 1]` by the box, flattened: ``(dim, B)``."""
    lo, hi = dset.box()
    rows = []
    for k in FLOATS:
        v = np.asarray(getattr(p, k), np.float64)
        width = np.where(hi[k] > lo[k], hi[k] - lo[k], 1.0)
        rows.append(((v - lo[k][..., None]) / width[..., None]).reshape(-1, v.shape[-1]))
    return np.concatenate(rows, axis=0)


def from_unit(dset: DisturbanceSet, x: np.ndarray, seed, dtype=np.float32) -> Point:
    """Inverse of :func:`to_unit` for ``x`` of shape ``(dim, B)`` (not projected)."""
    lo, hi = dset.box()
    f, i = {}, 0
    for k in FLOATS:
        size = int(np.size(lo[k]))
        block = x[i : i + size].reshape(np.shape(lo[k]) + (x.shape[-1],))
        f[k] = jnp.asarray(lo[k][..., None] + (hi[k] - lo[k])[..., None] * block, dtype)
        i += size
    return Point(**f, seed=jnp.asarray(seed, jnp.uint32))


def take(p: Point, idx) -> Point:
    return jax.tree.map(lambda a: a[..., idx], p)


def concat(points: list[Point]) -> Point:
    return jax.tree.map(lambda *a: jnp.concatenate(a, axis=-1), *points)


def disturbance(dset: DisturbanceSet, p: Point, dtype):
    """The disturbance of a batch of points: :class:`~jaxsmc.dynamics.disturbances.Sines` plus
    :class:`Ramps` (the sines alone when J = 0)."""
    cast = lambda a: jnp.asarray(a, dtype)  # noqa: E731
    sines = D.Sines(cast(p.amp), cast(p.omega), cast(p.phase))
    if dset.J == 0:
        return sines
    return D.Sum((sines, Ramps(cast(p.step_time), cast(p.step_size), jnp.asarray(dset.tau, dtype))))


def apply(dset: DisturbanceSet, cfg: Config, p: Point) -> Config:
    """The batched config of the points ``p`` on top of the unbatched ``cfg``: the scenario
    machinery of :func:`jaxsmc.batch.scenarios.apply` (model mismatch, initial offsets, noise,
    the airframe), with the set's disturbance replacing the preset's."""
    std = jnp.stack([p.noise[0], p.noise[1]] * 3 + [p.noise[2], p.noise[3]] * 3, axis=0)
    delay_max = dset.airframe_spec.get("delay", [0.0, 0.0])[1]
    sc = S.Scenarios(
        index=jnp.zeros(p.seed.shape, jnp.int32),
        seed=p.seed,
        sines={"amp": p.amp, "freq": p.omega, "phase": p.phase},
        model={"mass": p.mass, "inertia": p.inertia, "drag": p.drag},
        initial={"offset": p.offset},
        noise=None if not any(dset.noise) else {"std": std},
        rest={"offset": jnp.zeros((3,) + p.seed.shape, p.offset.dtype)} if dset.rest else None,
        airframe=dset.airframe_draws(p.airframe) if dset.airframe else None,
        sensing_delay_max=float(delay_max),
    )
    out = S.apply(cfg, sc)
    return dataclasses.replace(out, disturbance=disturbance(dset, p, cfg.x0.dtype))


@functools.lru_cache(maxsize=64)
def applier(dset: DisturbanceSet):
    """``(cfg, points) -> batched config``: :func:`apply` for this set, one object per set (it
    is a static argument of compiled functions)."""
    return functools.partial(apply, dset)
