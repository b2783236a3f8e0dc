r"""Disturbance scenarios as data, sampled from a PRNG key.

A scenario spec (:mod:`jaxsmc.batch.families`: the families, their keys and ranges, the
packaged specs) turns families on; :func:`sample` draws a batch of :class:`Scenarios` from a key
and :func:`apply` puts them into a config.

Airframes: a config's ``[scale]`` (:class:`~jaxsmc.sim.built.ScenarioScale`) scales what a family
draws to the airframe: position offsets (``initial``, ``rest``) by ``length``, the disturbances of
the translational channels by ``accel`` and of the attitude channels by ``ang_accel``. All are 1 in
the ``paper`` preset; the airframe presets document theirs.

Determinism: scenario ``i`` of a split is drawn from ``fold_in(split_key, i)`` with threefry, so it
is the same whatever the batch size, chunking or device count, on any machine; named splits
``train``, ``val`` and ``test`` fold different constants into the seed's key, giving disjoint,
independent streams.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from .._pytree import Array, pytree_dataclass
from ..contracts import Disturbance
from ..control import references
from ..dynamics import disturbances as D
from ..dynamics.rotors import RotorParams
from ..sim.built import Config
from ..sim.config import ConfigError
from .families import FAMILIES, FAMILY_IDS, Spec

SPLITS = {"train": 1, "val": 2, "test": 3}


@pytree_dataclass(static=("sensing_delay_max",))
class Scenarios:
    """A batch of scenarios; array leaves have a trailing batch axis. Families that are off are None.

    index: position in its split, ``(B,)`` int32; seed: per-scenario uint32 seed of its noise streams.
    """

    index: Array
    seed: Array
    paper: Any = None  # dict(amplitude (B,))
    sines: Any = None  # dict(amp, freq, phase (6,K,B), D (6,B), xi (6,B))
    gusts: Any = None  # dict(sigma (3,B), tau (B,), length_scale (B,))
    steps: Any = None  # dict(time, size (6,J,B))
    model: Any = None  # dict(mass (B,), inertia (3,B), drag (6,B)) relative perturbations
    initial: Any = None  # dict(offset (12,B))
    noise: Any = None  # dict(std (12,B))
    rest: Any = None  # dict(offset (3,B)) position offsets of a start at rest
    # dict(tau_up, tau_down, kf, km, mass, arm, t_max, t_min, delay (B,), inertia (3,B), drag (6,B))
    airframe: Any = None
    sensing_delay_max: float = 0.0  # s: the bound of airframe.delay (static: sizes the delay buffer)

    @property
    def n(self) -> int:
        return int(self.index.shape[-1])


def _u(key, lo_hi, shape=()):
    lo, hi = lo_hi
    return jax.random.uniform(key, shape, jnp.float32, lo, hi)


def _draw_one(key, spec: Spec) -> dict:
    """One scenario's parameters (no batch axis)."""
    k = lambda fam, i=0: jax.random.fold_in(jax.random.fold_in(key, FAMILY_IDS[fam]), i)  # noqa: E731
    out: dict[str, Any] = {"seed": jax.random.bits(jax.random.fold_in(key, 0), (), jnp.uint32)}
    if spec.paper is not None:
        out["paper"] = {"amplitude": _u(k("paper"), spec.paper.amplitude)}
    if spec.sines is not None:
        s = spec.sines
        K = s.K
        raw = _u(k("sines", 0), (0.05, 1.0), (6, K))
        freq = _u(k("sines", 1), s.freq, (6, K))
        phase = _u(k("sines", 2), (0.0, 2 * np.pi), (6, K))
        Dm = _u(k("sines", 3), s.D, (6, 1))
        xim = _u(k("sines", 4), s.xi, (6, 1))
        amp = raw * Dm / jnp.sum(raw, axis=1, keepdims=True)  # sum |a| = D
        slope = jnp.sum(amp * freq, axis=1, keepdims=True)
        amp = amp * jnp.minimum(1.0, xim / jnp.maximum(slope, 1e-30))  # sum |a| w <= xi
        out["sines"] = {
            "amp": amp,
            "freq": freq,
            "phase": phase,
            "D": jnp.sum(amp, axis=1),
            "xi": jnp.sum(amp * freq, axis=1),
        }
    if spec.gusts is not None:
        g = spec.gusts
        L = _u(k("gusts", 1), g.length_scale)
        out["gusts"] = {
            "sigma": _u(k("gusts", 0), g.sigma, (3,)),
            "length_scale": L,
            "tau": L / g.airspeed,
        }
    if spec.steps is not None:
        st = spec.steps
        out["steps"] = {
            "time": _u(k("steps", 0), st.time, (6, st.J)),
            "size": _u(k("steps", 1), st.size, (6, st.J)),
        }
    if spec.model is not None:
        m = spec.model
        out["model"] = {
            "mass": _u(k("model", 0), m.mass),
            "inertia": _u(k("model", 1), m.inertia, (3,)),
            "drag": _u(k("model", 2), m.drag, (6,)),
        }
    if spec.initial is not None:
        i = spec.initial
        parts = [
            _u(k("initial", j), getattr(i, name), (3,))
            for j, name in enumerate(("position", "velocity", "angle", "rate"))
        ]
        # state order (x, xdot, y, ydot, z, zdot, phi, phidot, ...): interleave value and rate
        out["initial"] = {
            "offset": jnp.stack([parts[0], parts[1], parts[2], parts[3]], 0)
            .reshape(2, 2, 3)
            .transpose(0, 2, 1)
            .reshape(12)
        }
    if spec.noise is not None:
        n = spec.noise
        out["noise"] = {"std": jnp.asarray([n.position, n.velocity] * 3 + [n.angle, n.rate] * 3, jnp.float32)}
    if spec.rest is not None:
        out["rest"] = {"offset": _u(k("rest"), spec.rest.offset, (3,))}
    if spec.airframe is not None:
        shapes = {"inertia": (3,), "drag": (6,)}
        ranges = dataclasses.asdict(spec.airframe)
        out["airframe"] = {
            key: _u(k("airframe", j), r, shapes.get(key, ())) for j, (key, r) in enumerate(ranges.items())
        }
    return out


def split_key(seed: int, split: str):
    """The root key of a named split: disjoint, independent streams for train, val and test."""
    if split not in SPLITS:
        raise ConfigError(f"unknown split {split!r}; known: {', '.join(SPLITS)}")
    return jax.random.fold_in(jax.random.key(seed), SPLITS[split])


@functools.lru_cache(maxsize=32)
def _sampler(spec: Spec):
    """Compiled ``(key, indices (n,)) -> draws`` for one spec (hashable): built once per spec, so
    drawing a new batch (a tuning draws one every few steps) does not retrace or recompile."""
    return jax.jit(jax.vmap(lambda key, i: _draw_one(jax.random.fold_in(key, i), spec), in_axes=(None, 0)))


def sample(key, spec: Spec, n: int, start: int = 0) -> Scenarios:
    """Scenarios ``start … start+n-1`` of the stream ``key`` (see :func:`split_key`)."""
    if n < 1:
        raise ConfigError(f"scenario count must be positive, got {n}")
    idx = jnp.arange(start, start + n, dtype=jnp.int32)
    draws = _sampler(spec)(key, idx)
    last = lambda a: jnp.moveaxis(a, 0, -1)  # noqa: E731  (batch becomes the minor axis)
    draws = jax.tree.map(last, draws)
    delay = 0.0 if spec.airframe is None else spec.airframe.delay[1]
    return Scenarios(index=idx, seed=draws.pop("seed"), **draws, sensing_delay_max=float(delay))


def apply(cfg: Config, sc: Scenarios) -> Config:
    """The batched config of ``sc`` on top of the unbatched ``cfg``: every leaf of ``cfg`` gets a
    trailing unit axis (shared), scenario leaves have the batch axis; the enabled families'
    disturbances replace ``cfg.disturbance``."""
    dtype = cfg.x0.dtype
    cast = lambda a: jnp.asarray(a, dtype)  # noqa: E731
    base = jax.tree.map(lambda a: jnp.asarray(a)[..., None], cfg)
    B = sc.index.shape[-1]
    parts: list[Disturbance] = []
    if sc.paper is not None:
        parts.append(
            D.Sine(
                cast(sc.paper["amplitude"]),
                base.disturbance.omega if isinstance(base.disturbance, D.Sine) else cast(1.0),
            )
        )
    if sc.sines is not None:
        parts.append(D.Sines(cast(sc.sines["amp"]), cast(sc.sines["freq"]), cast(sc.sines["phase"])))
    if sc.gusts is not None:
        parts.append(D.Gust(cast(sc.gusts["sigma"]), cast(sc.gusts["tau"]), sc.seed))
    if sc.steps is not None:
        parts.append(D.Steps(cast(sc.steps["time"]), cast(sc.steps["size"])))
    dist: Disturbance = (
        parts[0]
        if len(parts) == 1
        else D.Sum(tuple(parts))
        if parts
        else D.Sine(jnp.zeros((1,), dtype), jnp.ones((1,), dtype))
    )
    scale = base.scale
    if parts:  # exact when the scales are 1
        dist = D.Scaled(dist, jnp.concatenate([cast(scale.accel)] * 3 + [cast(scale.ang_accel)] * 3))
    x0 = jnp.broadcast_to(base.x0, base.x0.shape[:1] + (B,))
    if sc.rest is not None:
        x0 = _at_rest(cfg.model, base, cast(sc.rest["offset"]) * scale.length, B)
    if sc.initial is not None:
        off = cast(sc.initial["offset"])
        one = jnp.ones_like(cast(scale.length))
        x0 = cfg.model.offset_start(x0, off * jnp.stack([cast(scale.length), one] * 3 + [one, one] * 3))
    plant, nominal = base.plant, None
    if sc.model is not None:
        plant = cfg.model.scaled(plant, *(cast(sc.model[k]) for k in ("mass", "inertia", "drag")))
        nominal = base.plant
    actuator, nominal_actuator = base.actuator_params, None
    sim, sensing_delay = base.sim, None
    if sc.airframe is not None:
        draws = {k: cast(v) for k, v in sc.airframe.items()}
        plant = cfg.model.scaled(plant, draws["mass"], draws["inertia"], draws["drag"])
        actuator = _perturb_rotors(actuator, draws)
        nominal, nominal_actuator = base.plant, base.actuator_params
        if sc.sensing_delay_max > 0:
            sensing_delay = cast(sc.airframe["delay"])
            sim = dataclasses.replace(sim, sensing_delay_max=sc.sensing_delay_max)
    noise = None if sc.noise is None else D.MeasurementNoise(cast(sc.noise["std"]), sc.seed)
    return dataclasses.replace(
        base,
        sim=sim,
        sensing_delay=sensing_delay,
        x0=x0,
        disturbance=dist,
        plant=plant,
        nominal=nominal,
        actuator_params=actuator,
        nominal_actuator=nominal_actuator,
        noise=noise,
    )


def _perturb_rotors(act, a: dict):
    """The true rotor parameters of an ``airframe`` draw ``a``."""
    if not isinstance(act, RotorParams):
        raise ConfigError("airframe: perturbs the rotors; the config has no rotor actuator")
    w_max = act.w_max * jnp.sqrt(1 + a["t_max"])
    act = dataclasses.replace(
        act,
        kf=act.kf * (1 + a["kf"]),
        km=act.km * (1 + a["km"]),
        arm=act.arm * (1 + a["arm"]),
        w_max=w_max,
        w_min=jnp.maximum(act.w_min, w_max * jnp.sqrt(a["t_min"])),
        tau_up=act.tau_up * a["tau_up"],
        tau_down=act.tau_down * a["tau_down"],
    )
    return act


def _at_rest(plant, base: Config, offset, B: int):
    """Initial states ``(n_x0, B)`` at rest and level at the reference's starting point (yaw: the
    reference's) plus ``offset (3, B)`` in position (the plant's :meth:`rest_state`)."""
    r0 = references.at(base.reference, jnp.zeros((), base.x0.dtype))[0]  # (x, y, z, psi, ...)
    r0 = jnp.broadcast_to(r0.reshape(4, -1), (4, B))
    return plant.rest_state(r0[:3] + offset, r0[3])


def take(sc: Scenarios, sl) -> Scenarios:
    """Scenarios ``sl`` (a slice or index array) of a batch."""
    return jax.tree.map(lambda a: a[..., sl], sc)


def table(sc: Scenarios) -> dict[str, np.ndarray]:
    """Flat per-scenario columns of the drawn family parameters, for CSV and npz."""
    cols = {"index": np.asarray(sc.index), "seed": np.asarray(sc.seed)}
    for fam in FAMILIES:
        d = getattr(sc, fam)
        if d is None:
            continue
        for key, a in d.items():
            a = np.asarray(a)
            if a.ndim == 1:
                cols[f"{fam}.{key}"] = a
            else:
                flat = a.reshape(-1, a.shape[-1])
                for j, row in enumerate(flat):
                    cols[f"{fam}.{key}[{j}]"] = row
    return cols
