"""The tuning config: its schema (:data:`SCHEMA`, :class:`~jaxsmc._schema.Field` s as the
simulator config's) and defaults (:data:`DEFAULTS`), :func:`validate` (fills the defaults, checks
every field and the rules between them and names the one that is wrong), the packaged default
(:func:`default_config`), the simulator config a tuning config starts from (:func:`base_raw`) and
its tuned parameters (:func:`tuned_params`).

The sections: ``[base]`` the simulator config tuned (preset, surface or ``""`` for the preset's
own controller, ``set`` overrides, start gains file), ``[tune]`` the tuned gains and their
bounds, ``[scenarios]`` the scenario family and split sizes, ``[cost]`` the weights and caps of
:mod:`jaxsmc.tuner.cost`, ``[optim]`` the optimiser and loop of :mod:`jaxsmc.tuner.loop`,
``[eval]`` the evaluation horizon and the long-horizon check (``long_T`` s, 0: none, of
``long_starts`` rest starts, :mod:`jaxsmc.batch.long_horizon`), ``[baseline]`` the gradient-free baseline of
:mod:`jaxsmc.tuner.baselines` and ``[robust]`` the robust cost (``mode``: ``"none"``, ``"cvar"``
the CVaR at level ``alpha`` of each minibatch's scenario costs, or ``"minmax"`` the mean cost of a
pool of ``pool`` scenarios of the disturbance set ``set`` (a TOML file of :mod:`jaxsmc.robust.sets`,
``""``: its defaults) that an ``attack_steps``-step attack refreshes every ``every`` steps, with
``weight`` and the minibatch's with ``1 - weight``; ``attack_cost``: what the attack maximises,
``"tuning"`` the tuning cost or a cost of :mod:`jaxsmc.robust.costs`; ``select``: which validated
gains are the best, ``"val"`` those of the lowest validation cost, ``"attack"`` those of the lowest
worst case that a validation attack of ``val_starts`` starts x ``val_iters`` iterations on
``attack_cost`` finds, among those whose validation cost is at most ``slack`` times the starting
gains' (0: no limit); :mod:`jaxsmc.tuner.robust`; ``method``: how the min-max is searched,
``"gradient"`` the optimiser of ``[optim]`` on the loss above, ``"cmaes"`` CMA-ES on the pool's
worst case with the chattering and cost as constraints, ``sigma0``, ``popsize``,
``attack_starts`` and ``penalty`` its settings, :mod:`jaxsmc.tuner.robust_es`). A run that
cannot go on raises :class:`TuningError`.
"""

from __future__ import annotations

import copy
import tomllib
from importlib import resources
from typing import Any

from .._schema import Field, check_value, did_you_mean
from ..batch import families
from ..batch.long_horizon import WINDOW as LONG_WINDOW
from ..control import surrogates
from ..sim.config import ConfigError, load, tunable_specs
from . import reparam as R


def _real(lo=None, hi=None, lo_open=False) -> Field:
    return Field("real", lo, hi, lo_open)


def _int(lo) -> Field:
    return Field("int", lo)


def _one_of(*choices) -> Field:
    return Field("str", choices=choices)


SCHEMA: dict[str, dict[str, Field]] = {
    "base": {"preset": Field("text"), "surface": Field("text"), "set": Field("list"), "gains": Field("text")},
    "tune": {"params": Field("list"), "bounds": Field("table")},
    "scenarios": {
        "family": Field("text"),
        "seed": _int(0),
        "batch": _int(1),
        "reuse": _int(1),
        "val": _int(1),
        "test": _int(1),
    },
    "cost": {
        "tracking": _one_of("ise", "itae"),
        "w_position": _real(0.0),
        "w_attitude": _real(0.0),
        "w_chatter": _real(0.0),
        "w_effort": _real(0.0),
        "w_adapt": _real(0.0),
        "w_safety": _real(0.0),
        "e_safe": _real(0.0, lo_open=True),
        "a_safe": _real(0.0, 1.5, lo_open=True),
        "chatter_from": _real(0.0),
        "chatter_cap": _real(0.0),
        "dual_rate": _real(0.0),
        "term_cap": _real(0.0),
    },
    "optim": {
        "steps": _int(1),
        "lr": _real(0.0, lo_open=True),
        "warmup": _int(0),
        "clip": _real(0.0, lo_open=True),
        "horizons": Field("list"),
        "val_every": _int(1),
        "checkpoint_every": _int(1),
        "max_skip_share": _real(0.0, 1.0),
        "rollback": _real(0.0),
        "gradient": _one_of("reverse", "forward"),
        "surrogate": _one_of(*surrogates.MODES),
    },
    "eval": {"T": _real(0.0, lo_open=True), "long_T": _real(0.0), "long_starts": _int(1)},
    "baseline": {
        "method": _one_of("cmaes", "tpe", "none"),
        "sigma0": _real(0.0, lo_open=True),
        "popsize": _int(0),
        "batch": _int(0),
    },
    "robust": {
        "mode": _one_of("none", "cvar", "minmax"),
        "alpha": _real(0.0, 1.0),
        "every": _int(1),
        "pool": _int(1),
        "attack_steps": _int(1),
        "weight": _real(0.0, 1.0),
        "set": Field("text"),
        "attack_cost": Field("text"),
        "select": _one_of("val", "attack"),
        "slack": _real(0.0),
        "val_starts": _int(1),
        "val_iters": _int(1),
        "method": _one_of("gradient", "cmaes"),
        "sigma0": _real(0.0, lo_open=True),
        "popsize": _int(0),
        "attack_starts": _int(1),
        "penalty": _real(0.0),
    },
}
"""Every field of a tuning config (the one :class:`~jaxsmc._schema.Field` schema of the simulator
config too); a ``list`` or ``table`` field's items are checked by :func:`validate`'s rules."""

DEFAULTS: dict[str, dict[str, Any]] = {
    "base": {"preset": "paper", "surface": "itsmc", "set": [], "gains": ""},
    "tune": {"params": ["lam1", "lam2", "gam1", "gam2", "eps", "tau"], "bounds": {}},
    "scenarios": {"family": "mixed", "seed": 0, "batch": 32, "reuse": 2, "val": 64, "test": 256},
    "cost": {
        "tracking": "itae",
        "w_position": 1.0,
        "w_attitude": 0.25,
        "w_chatter": 0.5,
        "w_effort": 0.0,
        "w_adapt": 0.0,
        "w_safety": 1.0,
        "e_safe": 1.5,
        "a_safe": 0.8,
        "chatter_from": 1.0,
        "chatter_cap": 0.0,
        "dual_rate": 0.0,
        "term_cap": 10.0,
    },
    "optim": {
        "steps": 100,
        "lr": 0.05,
        "warmup": 5,
        "clip": 1.0,
        "horizons": [[0, 2.0], [40, 4.0]],
        "val_every": 10,
        "checkpoint_every": 10,
        "max_skip_share": 0.5,
        "rollback": 3.0,
        "gradient": "reverse",
        "surrogate": "ste",
    },
    "eval": {"T": 20.0, "long_T": 0.0, "long_starts": 8},
    "baseline": {"method": "cmaes", "sigma0": 0.5, "popsize": 0, "batch": 0},
    "robust": {
        "mode": "none",
        "alpha": 0.75,
        "every": 10,
        "pool": 32,
        "attack_steps": 3,
        "weight": 0.5,
        "set": "",
        "attack_cost": "tuning",
        "select": "val",
        "slack": 1.1,
        "val_starts": 64,
        "val_iters": 4,
        "method": "gradient",
        "sigma0": 0.2,
        "popsize": 0,
        "attack_starts": 64,
        "penalty": 20.0,
    },
}
"""The value of every field a tuning config leaves out."""


class TuningError(RuntimeError):
    """The run cannot go on (e.g. most gradients were not finite); the message says why."""


QUICK = {
    "optim": {"steps": 6, "val_every": 3, "checkpoint_every": 3, "warmup": 1},
    "scenarios": {"batch": 8, "val": 16, "test": 32},
    "baseline": {"method": "none"},
    "eval": {"long_T": 0.0},
}
"""What ``--quick`` sets (and the first training horizon alone): a run of minutes that shows the
whole pipeline, not a tuning to ship."""


def apply_tuning_overrides(raw: dict, overrides: list[str]) -> dict:
    """``raw`` (a tuning config, unvalidated) with ``SECTION.KEY=VALUE`` overrides of its own
    sections (``optim.steps=10``, ``scenarios.family=rest``); values parse as on the simulator's
    ``--set``. Unknown sections or keys name themselves."""
    from ..sim.config import parse_value

    raw = copy.deepcopy(raw)
    for item in overrides:
        key, sep, value = item.partition("=")
        parts = key.strip().split(".")
        if not sep or len(parts) != 2:
            raise ConfigError(f"--set {item!r}: expected SECTION.KEY=VALUE")
        sec, field = parts
        if sec not in SCHEMA:
            raise ConfigError(f"--set {item!r}: unknown tuning section {sec!r}; known: {', '.join(SCHEMA)}")
        if field not in SCHEMA[sec]:
            raise _unknown(sec, field)
        raw.setdefault(sec, {})[field] = parse_value(value.strip())
    return raw


def quick(raw: dict) -> dict:
    """``raw`` shrunk to the :data:`QUICK` size, its horizons cut to the first one."""
    raw = copy.deepcopy(raw)
    for sec, fields in QUICK.items():
        raw.setdefault(sec, {}).update(fields)
    hz = raw["optim"].get("horizons", DEFAULTS["optim"]["horizons"])
    raw["optim"]["horizons"] = [[0, float(hz[0][1])]] if hz else hz
    return raw


def default_config() -> dict:
    """The packaged default tuning config (``presets/tune_default.toml``), validated."""
    return validate(
        tomllib.loads(resources.files("jaxsmc").joinpath("presets", "tune_default.toml").read_text())
    )


def _unknown(sec: str, key: str) -> ConfigError:
    return ConfigError(
        f"unknown key {sec}.{key!r}{did_you_mean(key, SCHEMA[sec])}; known keys: {', '.join(SCHEMA[sec])}"
    )


def validate(raw: dict) -> dict:
    """Fill defaults and check a tuning config against :data:`SCHEMA` and the rules between
    fields; errors name the dotted field (and the nearest known key of a misspelt one)."""
    out = copy.deepcopy(DEFAULTS)
    for sec, table in raw.items():
        if sec not in SCHEMA:
            raise ConfigError(
                f"unknown section [{sec}]{did_you_mean(sec, SCHEMA)}; known: {', '.join(SCHEMA)}"
            )
        for k, v in table.items():
            if k not in SCHEMA[sec]:
                raise _unknown(sec, k)
            out[sec][k] = v
    for sec, fields in SCHEMA.items():
        for k, field in fields.items():
            out[sec][k] = check_value(f"{sec}.{k}", field, out[sec][k])
    sc, c, o = out["scenarios"], out["cost"], out["optim"]
    tuned_params(out)  # the base config must load, and name the tuned gains of its controller
    if c["w_position"] + c["w_attitude"] <= 0:
        raise ConfigError("cost: w_position + w_attitude must be positive")
    if 0 < c["term_cap"] < 1:
        raise ConfigError(f"cost.term_cap: 0 (off) or at least 1 (the paper's level), got {c['term_cap']:g}")
    if c["dual_rate"] > 0 and not (c["chatter_cap"] > 0 and c["w_chatter"] > 0):
        raise ConfigError(
            "cost.dual_rate: needs cost.chatter_cap > 0 (the constraint) and "
            "cost.w_chatter > 0 (the multiplier's starting value)"
        )
    if 0 < o["rollback"] <= 1:
        raise ConfigError(f"optim.rollback: 0 (off) or a factor above 1, got {o['rollback']:g}")
    hz = o["horizons"]
    if not (isinstance(hz, list) and hz and all(isinstance(h, list) and len(h) == 2 for h in hz)):
        raise ConfigError(f"optim.horizons: expected [[from_step, seconds], ...], got {hz!r}")
    if hz[0][0] != 0 or any(b[0] <= a[0] for a, b in zip(hz, hz[1:])):
        raise ConfigError("optim.horizons: steps must start at 0 and increase")
    for i, (_, T) in enumerate(hz):
        check_value(f"optim.horizons[{i}]", SCHEMA["eval"]["T"], T)
        if c["chatter_from"] >= T:
            raise ConfigError(
                f"cost.chatter_from: {c['chatter_from']:g} s must be below every "
                f"training horizon (optim.horizons[{i}] is {T:g} s)"
            )
    long_T = out["eval"]["long_T"]
    if 0 < long_T < 2 * LONG_WINDOW:
        raise ConfigError(
            f"eval.long_T: 0 (no long-horizon check) or at least {2 * LONG_WINDOW:g} s (two "
            f"{LONG_WINDOW:g} s windows), got {long_T:g}"
        )
    b = out["baseline"]
    if b["popsize"] == 1:
        raise ConfigError("baseline.popsize: 0 (CMA's default) or at least 2, got 1")
    r = out["robust"]
    if r["alpha"] >= 1.0:
        raise ConfigError(
            f"robust.alpha: must be below 1 (the share of scenarios below the tail), got {r['alpha']:g}"
        )
    from ..robust.costs import COSTS

    if r["attack_cost"] not in ("tuning", *COSTS):
        raise ConfigError(
            f"robust.attack_cost: expected 'tuning' or one of {', '.join(COSTS)}, got {r['attack_cost']!r}"
        )
    if 0 < r["slack"] < 1:
        raise ConfigError(f"robust.slack: 0 (off) or a factor of at least 1, got {r['slack']:g}")
    if r["method"] == "cmaes" and r["mode"] != "minmax":
        raise ConfigError(
            f"robust.method = 'cmaes' searches the min-max: robust.mode must be 'minmax', got {r['mode']!r}"
        )
    if r["popsize"] == 1:
        raise ConfigError("robust.popsize: 0 (CMA's default) or at least 2, got 1")
    if r["method"] == "cmaes" and r["pool"] > r["attack_starts"] * r["attack_steps"]:
        raise ConfigError(
            f"robust.pool: the CMA-ES search fills its pool from one attack of robust.attack_starts x "
            f"robust.attack_steps = {r['attack_starts'] * r['attack_steps']} points, got {r['pool']}"
        )
    if r["mode"] == "minmax" or r["select"] == "attack":
        from ..robust.set_toml import load_set

        load_set(r["set"] or None)
    families.check_airframe(families.load_spec(sc["family"]), base_raw(out))
    return out


def base_raw(tc: dict, T: float | None = None, train: bool = False) -> dict:
    """The resolved simulator config of a tuning config, at horizon ``T``; the training one
    (``train``) counts chattering from ``cost.chatter_from`` on."""
    b = tc["base"]
    over = list(b["set"]) + ([f"sim.T={T}"] if T is not None else [])
    if train and tc["cost"]["chatter_from"] > 0:
        over.append(f"metrics.tv_from={tc['cost']['chatter_from']}")
    return load(b["preset"], surface=b["surface"] or None, overrides=over, gains_file=b["gains"] or None)


def tuned_params(tc: dict) -> tuple:
    """The tuned parameters (:func:`jaxsmc.tuner.reparam.make_params`) of ``tune.params`` and
    ``tune.bounds``, from the gain table of the base config's controller."""
    return R.make_params(tc["tune"]["params"], tc["tune"]["bounds"], tunable_specs(base_raw(tc)))


def controller_name(tc: dict) -> str:
    """What the tuned controller is called in the run's lines and files: ``base.surface``, or
    the controller kind of the base preset when that is empty (e.g. ``pid``)."""
    return tc["base"]["surface"] or base_raw(tc)["controller"]["kind"]
