r"""Disturbance scenarios as data, sampled from a PRNG key.

A scenario spec (TOML) turns families on by naming their tables; each table's keys override the
family defaults in :data:`FAMILIES` (ranges are ``[min, max]``, drawn uniformly). Families combine:
the disturbances of all enabled families add up and **replace** the preset's disturbance; ``model``,
``initial`` and ``noise`` change the plant, the initial state and what the controller sees.

=========== ====================================================================================
family      what it draws (per scenario)
=========== ====================================================================================
``paper``   :math:`d_i = A\sin(\omega t)` on all six channels, :math:`A \in` ``amplitude``
``sines``   per channel K sinusoids, frequencies in ``freq`` (rad/s), random phases; amplitudes
            scaled so that :math:`|d_i| \le D` and :math:`|\dot d_i| \le \xi` (Assumption 2) with
            D in ``D`` and ξ in ``xi`` drawn per scenario; the bounds reached are reported
``gusts``   Dryden-style coloured noise on x, y, z (:class:`~jaxsmc.dynamics.disturbances.Gust`): intensity
            σ in ``sigma`` (m/s²) per axis, correlation time L/V with L in ``length_scale`` (m),
            V = ``airspeed`` (m/s)
``steps``   ``J`` steps per channel at times in ``time`` (s), sizes in ``size`` (breaks Assumption 2)
``model``   true plant mass, inertias and drags scaled by 1 + δ, δ in ``mass``, ``inertia``,
            ``drag``; the controller keeps the nominal model (model mismatch)
``initial`` offsets added to the preset's initial state: ``position`` (m), ``velocity`` (m/s),
            ``angle`` (rad), ``rate`` (rad/s)
``noise``   Gaussian measurement noise, standard deviations ``position``, ``velocity``,
            ``angle``, ``rate``
``rest``    a start at rest, level, hovering at the reference's starting point plus a position
            offset in ``offset`` (m, per axis); replaces the preset's initial state (``initial``
            offsets, if on, add to it)
``airframe`` the airframe's uncertainty, on the plant and the rotor actuator (needs
            ``actuator.kind = "rotors"``): motor time constants times a factor in ``tau_up`` and
            ``tau_down`` (drawn apart), ``kf``, ``km``, ``mass``, ``inertia`` (per axis), ``arm``
            and ``drag`` (all six) scaled by 1 + δ, the maximum thrust by 1 + δ with δ in
            ``t_max``, a minimum thrust of ``t_min`` times the maximum and a sensing delay
            in ``delay`` (s, on top of ``sim.delay``; fractions of a sample interpolated); the
            controller keeps the nominal plant and actuator (:func:`check_airframe`: every
            draw can hover)
=========== ====================================================================================

Airframes: a config's ``[scale]`` (:class:`~jaxsmc.sim.config.ScenarioScale`) scales what a family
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
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from .._pytree import Array, pytree_dataclass
from ..contracts import Disturbance
from ..control import references
from ..dynamics import disturbances as D
from ..dynamics.rotors import RotorParams
from ..sim.config import Config, ConfigError

# Defaults and the allowed range of each key: (default, lo, hi). A range key's default is [min, max].
FAMILIES: dict[str, dict[str, tuple]] = {
    "paper": {"amplitude": ([0.5, 2.0], 0.0, 1e3), "omega": (1.0, 0.0, 1e3)},
    "sines": {
        "K": (3, 1, 16),
        "D": ([0.2, 1.5], 0.0, 1e3),
        "xi": ([0.5, 3.0], 0.0, 1e4),
        "freq": ([0.2, 6.0], 0.0, 1e3),
    },
    "gusts": {
        "sigma": ([0.0, 1.0], 0.0, 1e2),
        "length_scale": ([30.0, 200.0], 1e-3, 1e5),
        "airspeed": (10.0, 1e-3, 1e3),
    },
    "steps": {"J": (2, 1, 16), "size": ([-1.0, 1.0], -1e3, 1e3), "time": ([1.0, 15.0], 0.0, 1e6)},
    "model": {
        "mass": ([-0.2, 0.2], -0.9, 10.0),
        "inertia": ([-0.2, 0.2], -0.9, 10.0),
        "drag": ([-0.5, 0.5], -1.0, 10.0),
    },
    "initial": {
        "position": ([-0.5, 0.5], -1e3, 1e3),
        "velocity": ([-0.2, 0.2], -1e3, 1e3),
        "angle": ([-0.2, 0.2], -1.5, 1.5),
        "rate": ([-0.2, 0.2], -1e2, 1e2),
    },
    "noise": {
        "position": (0.005, 0.0, 1e2),
        "velocity": (0.01, 0.0, 1e2),
        "angle": (0.002, 0.0, 10.0),
        "rate": (0.01, 0.0, 1e2),
    },
    "rest": {"offset": ([-1.0, 1.0], -1e3, 1e3)},
    "airframe": {
        "tau_up": ([0.5, 2.0], 0.05, 20.0),
        "tau_down": ([0.5, 2.0], 0.05, 20.0),
        "kf": ([-0.1, 0.1], -0.9, 10.0),
        "km": ([-0.5, 0.5], -0.99, 10.0),
        "mass": ([-0.1, 0.1], -0.9, 10.0),
        "inertia": ([-0.2, 0.2], -0.9, 10.0),
        "arm": ([-0.05, 0.05], -0.5, 1.0),
        "t_max": ([-0.25, 0.0], -0.9, 1.0),
        "t_min": ([0.0, 0.03], 0.0, 0.5),
        "drag": ([-0.5, 0.5], -1.0, 10.0),
        "delay": ([0.0, 0.0], 0.0, 0.1),
    },
}
FAMILY_IDS = {name: i + 1 for i, name in enumerate(FAMILIES)}
SPLITS = {"train": 1, "val": 2, "test": 3}


def validate_spec(spec: dict) -> dict:
    """Fill defaults and check a spec: known families and keys, numbers in range, ``min <= max``."""
    if not isinstance(spec, dict) or not spec:
        raise ConfigError(f"scenario spec: expected at least one family table ({', '.join(FAMILIES)})")
    out: dict[str, dict] = {}
    for fam, table in spec.items():
        if fam not in FAMILIES:
            raise ConfigError(f"unknown scenario family {fam!r}; known: {', '.join(FAMILIES)}")
        if not isinstance(table, dict):
            raise ConfigError(f"{fam}: expected a table")
        fields = FAMILIES[fam]
        for key in table:
            if key not in fields:
                raise ConfigError(f"unknown key {fam}.{key!r}; known keys: {', '.join(fields)}")
        out[fam] = {}
        for key, (default, lo, hi) in fields.items():
            v = table.get(key, default)
            name = f"{fam}.{key}"
            if isinstance(default, list):
                if (
                    not isinstance(v, list)
                    or len(v) != 2
                    or not all(isinstance(a, (int, float)) and not isinstance(a, bool) for a in v)
                ):
                    raise ConfigError(f"{name}: expected a range [min, max], got {v!r}")
                v = [float(a) for a in v]
                if not all(np.isfinite(v)):
                    raise ConfigError(f"{name}: must be finite, got {v}")
                if v[0] > v[1]:
                    raise ConfigError(f"{name}: min {v[0]:g} > max {v[1]:g}")
                if v[0] < lo or v[1] > hi:
                    raise ConfigError(f"{name}: range {v} outside the allowed [{lo:g}, {hi:g}]")
            elif isinstance(default, int):
                if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
                    raise ConfigError(f"{name}: expected an integer in [{lo}, {hi}], got {v!r}")
            else:
                if (
                    isinstance(v, bool)
                    or not isinstance(v, (int, float))
                    or not np.isfinite(v)
                    or not lo <= v <= hi
                ):
                    raise ConfigError(f"{name}: expected a number in [{lo:g}, {hi:g}], got {v!r}")
                v = float(v)
            out[fam][key] = v
    return out


def family_names() -> list[str]:
    d = resources.files("jaxsmc").joinpath("presets", "scenarios")
    return sorted(p.name[:-5] for p in d.iterdir() if p.name.endswith(".toml"))


def load_spec(name_or_path: str) -> dict:
    """A packaged spec by name (``mixed``, ``paper``, ``sines``, ...) or a TOML file, validated."""
    if name_or_path.endswith(".toml") or Path(name_or_path).exists():
        try:
            raw = tomllib.loads(Path(name_or_path).read_text())
        except FileNotFoundError:
            raise ConfigError(f"scenario file {name_or_path!r} does not exist") from None
        except tomllib.TOMLDecodeError as err:
            raise ConfigError(f"scenario file {name_or_path!r} is not valid TOML: {err}") from None
    else:
        names = family_names()
        if name_or_path not in names:
            raise ConfigError(
                f"unknown scenario family {name_or_path!r}; packaged: {', '.join(names)}"
                " (or give a .toml file)"
            )
        raw = tomllib.loads(
            resources.files("jaxsmc").joinpath("presets", "scenarios", f"{name_or_path}.toml").read_text()
        )
    return validate_spec(raw)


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


def _draw_one(key, spec: dict) -> dict:
    """One scenario's parameters (no batch axis)."""
    k = lambda fam, i=0: jax.random.fold_in(jax.random.fold_in(key, FAMILY_IDS[fam]), i)  # noqa: E731
    out: dict[str, Any] = {"seed": jax.random.bits(jax.random.fold_in(key, 0), (), jnp.uint32)}
    if "paper" in spec:
        out["paper"] = {"amplitude": _u(k("paper"), spec["paper"]["amplitude"])}
    if "sines" in spec:
        s = spec["sines"]
        K = s["K"]
        raw = _u(k("sines", 0), (0.05, 1.0), (6, K))
        freq = _u(k("sines", 1), s["freq"], (6, K))
        phase = _u(k("sines", 2), (0.0, 2 * np.pi), (6, K))
        Dm = _u(k("sines", 3), s["D"], (6, 1))
        xim = _u(k("sines", 4), s["xi"], (6, 1))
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
    if "gusts" in spec:
        g = spec["gusts"]
        L = _u(k("gusts", 1), g["length_scale"])
        out["gusts"] = {
            "sigma": _u(k("gusts", 0), g["sigma"], (3,)),
            "length_scale": L,
            "tau": L / g["airspeed"],
        }
    if "steps" in spec:
        s = spec["steps"]
        out["steps"] = {
            "time": _u(k("steps", 0), s["time"], (6, s["J"])),
            "size": _u(k("steps", 1), s["size"], (6, s["J"])),
        }
    if "model" in spec:
        m = spec["model"]
        out["model"] = {
            "mass": _u(k("model", 0), m["mass"]),
            "inertia": _u(k("model", 1), m["inertia"], (3,)),
            "drag": _u(k("model", 2), m["drag"], (6,)),
        }
    if "initial" in spec:
        i = spec["initial"]
        parts = [
            _u(k("initial", j), i[name], (3,))
            for j, name in enumerate(("position", "velocity", "angle", "rate"))
        ]
        # state order (x, xdot, y, ydot, z, zdot, phi, phidot, ...): interleave value and rate
        out["initial"] = {
            "offset": jnp.stack([parts[0], parts[1], parts[2], parts[3]], 0)
            .reshape(2, 2, 3)
            .transpose(0, 2, 1)
            .reshape(12)
        }
    if "noise" in spec:
        n = spec["noise"]
        out["noise"] = {
            "std": jnp.asarray([n["position"], n["velocity"]] * 3 + [n["angle"], n["rate"]] * 3, jnp.float32)
        }
    if "rest" in spec:
        out["rest"] = {"offset": _u(k("rest"), spec["rest"]["offset"], (3,))}
    if "airframe" in spec:
        a = spec["airframe"]
        shapes = {"inertia": (3,), "drag": (6,)}
        out["airframe"] = {key: _u(k("airframe", j), a[key], shapes.get(key, ())) for j, key in enumerate(a)}
    return out


def check_airframe(spec: dict, raw: dict) -> None:
    """The ``airframe`` family of ``spec`` against a validated config ``raw``: it needs the rotor
    actuator, and its weakest draw (least thrust coefficient and maximum thrust, most mass) must
    still hover; a :class:`ConfigError` naming the field otherwise."""
    if "airframe" not in spec:
        return
    if raw["actuator"]["kind"] != "rotors":
        raise ConfigError(
            f"airframe: perturbs the rotors; the config's actuator.kind is {raw['actuator']['kind']!r}"
        )
    a, act, p = spec["airframe"], raw["actuator"], raw["plant"]
    thrust = 4 * act["kf"] * (1 + a["kf"][0]) * act["w_max"] ** 2 * (1 + a["t_max"][0])
    weight = p["m"] * (1 + a["mass"][1]) * p["g"]
    if thrust <= weight:
        raise ConfigError(
            f"airframe.t_max: the weakest draw (kf {a['kf'][0]:+g}, t_max {a['t_max'][0]:+g}, mass "
            f"{a['mass'][1]:+g}) has thrust-to-weight {thrust / weight:.3g} <= 1: it cannot hover"
        )


def split_key(seed: int, split: str):
    """The root key of a named split: disjoint, independent streams for train, val and test."""
    if split not in SPLITS:
        raise ConfigError(f"unknown split {split!r}; known: {', '.join(SPLITS)}")
    return jax.random.fold_in(jax.random.key(seed), SPLITS[split])


def _freeze(spec: dict) -> tuple:
    """A validated spec as a hashable value (lists become tuples), to key the compiled sampler."""
    return tuple(
        (fam, tuple((k, tuple(v) if isinstance(v, list) else v) for k, v in table.items()))
        for fam, table in spec.items()
    )


@functools.lru_cache(maxsize=32)
def _sampler(frozen: tuple):
    """Compiled ``(key, indices (n,)) -> draws`` for one spec: built once per spec, so drawing a
    new batch (a tuning draws one every few steps) does not retrace or recompile."""
    spec = {fam: {k: list(v) if isinstance(v, tuple) else v for k, v in table} for fam, table in frozen}
    return jax.jit(jax.vmap(lambda key, i: _draw_one(jax.random.fold_in(key, i), spec), in_axes=(None, 0)))


def sample(key, spec: dict, n: int, start: int = 0) -> Scenarios:
    """Scenarios ``start … start+n-1`` of the stream ``key`` (see :func:`split_key`)."""
    if n < 1:
        raise ConfigError(f"scenario count must be positive, got {n}")
    idx = jnp.arange(start, start + n, dtype=jnp.int32)
    draws = _sampler(_freeze(spec))(key, idx)
    last = lambda a: jnp.moveaxis(a, 0, -1)  # noqa: E731  (batch becomes the minor axis)
    draws = jax.tree.map(last, draws)
    delay = spec.get("airframe", {}).get("delay", (0.0, 0.0))[1]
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
        x0 = _at_rest(base, cast(sc.rest["offset"]) * scale.length, B)
    if sc.initial is not None:
        off = cast(sc.initial["offset"])
        one = jnp.ones_like(cast(scale.length))
        x0 = x0 + off * jnp.stack([cast(scale.length), one] * 3 + [one, one] * 3)
    plant, nominal = base.plant, None
    if sc.model is not None:
        m, J, K = (cast(sc.model[k]) for k in ("mass", "inertia", "drag"))
        plant = dataclasses.replace(
            plant,
            m=plant.m * (1 + m),
            Jx=plant.Jx * (1 + J[0]),
            Jy=plant.Jy * (1 + J[1]),
            Jz=plant.Jz * (1 + J[2]),
            K=plant.K * (1 + K),
        )
        nominal = base.plant
    actuator, nominal_actuator = base.actuator_params, None
    sim, sensing_delay = base.sim, None
    if sc.airframe is not None:
        plant, actuator = _perturb_airframe(plant, actuator, {k: cast(v) for k, v in sc.airframe.items()})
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


def _perturb_airframe(plant, act, a: dict):
    """The true plant and rotor parameters of an ``airframe`` draw ``a``."""
    if not isinstance(act, RotorParams):
        raise ConfigError("airframe: perturbs the rotors; the config has no rotor actuator")
    J = a["inertia"]
    plant = dataclasses.replace(
        plant,
        m=plant.m * (1 + a["mass"]),
        Jx=plant.Jx * (1 + J[0]),
        Jy=plant.Jy * (1 + J[1]),
        Jz=plant.Jz * (1 + J[2]),
        K=plant.K * (1 + a["drag"]),
    )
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
    return plant, act


def _at_rest(base: Config, offset, B: int):
    """Initial states ``(12, B)`` at rest and level at the reference's starting point (yaw: the
    reference's) plus ``offset (3, B)`` in position."""
    r0 = references.at(base.reference, jnp.zeros((), base.x0.dtype))[0]  # (x, y, z, psi, ...)
    r0 = jnp.broadcast_to(r0.reshape(4, -1), (4, B))
    zero = jnp.zeros((B,), base.x0.dtype)
    px, py, pz = jnp.unstack(r0[:3] + offset)
    return jnp.stack([px, zero, py, zero, pz, zero, zero, zero, zero, zero, r0[3], zero])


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
