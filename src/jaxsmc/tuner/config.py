"""The tuning config: its schema with every default (:data:`SCHEMA`), :func:`validate` (fills the
defaults, checks every field and names the one that is wrong), the packaged default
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
import difflib
import math
import tomllib
from importlib import resources
from typing import Any

from ..batch import families
from ..batch.long_horizon import WINDOW as LONG_WINDOW
from ..control import surrogates
from ..sim.config import ConfigError, load, tunable_specs
from . import reparam as R

SCHEMA: dict[str, dict[str, Any]] = {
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
            near = difflib.get_close_matches(field, SCHEMA[sec], n=1)
            hint = f" (did you mean {near[0]!r}?)" if near else ""
            raise ConfigError(f"unknown key {sec}.{field!r}{hint}; known keys: {', '.join(SCHEMA[sec])}")
        raw.setdefault(sec, {})[field] = parse_value(value.strip())
    return raw


def quick(raw: dict) -> dict:
    """``raw`` shrunk to the :data:`QUICK` size, its horizons cut to the first one."""
    raw = copy.deepcopy(raw)
    for sec, fields in QUICK.items():
        raw.setdefault(sec, {}).update(fields)
    hz = raw["optim"].get("horizons", SCHEMA["optim"]["horizons"])
    raw["optim"]["horizons"] = [[0, float(hz[0][1])]] if hz else hz
    return raw


def default_config() -> dict:
    """The packaged default tuning config (``presets/tune_default.toml``), validated."""
    return validate(
        tomllib.loads(resources.files("jaxsmc").joinpath("presets", "tune_default.toml").read_text())
    )


def _num(name, v, lo=None, hi=None, integer=False, lo_open=False):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or (integer and not isinstance(v, int)):
        raise ConfigError(f"{name}: expected {'an integer' if integer else 'a number'}, got {v!r}")
    if not math.isfinite(v):
        raise ConfigError(f"{name}: must be finite, got {v}")
    if lo is not None and (v < lo or (lo_open and v == lo)):
        raise ConfigError(f"{name}: must be {'>' if lo_open else '>='} {lo:g}, got {v:g}")
    if hi is not None and v > hi:
        raise ConfigError(f"{name}: must be <= {hi:g}, got {v:g}")
    return v


def validate(raw: dict) -> dict:
    """Fill defaults and check a tuning config; errors name the field."""
    out = copy.deepcopy(SCHEMA)
    for sec, table in raw.items():
        if sec not in SCHEMA:
            raise ConfigError(f"unknown section [{sec}]; known: {', '.join(SCHEMA)}")
        for k, v in table.items():
            if k not in SCHEMA[sec]:
                raise ConfigError(f"unknown key {sec}.{k!r}; known keys: {', '.join(SCHEMA[sec])}")
            out[sec][k] = v
    sc, c, o = out["scenarios"], out["cost"], out["optim"]
    tuned_params(out)  # the base config must load, and name the tuned gains of its controller
    if c["tracking"] not in ("ise", "itae"):
        raise ConfigError(f"cost.tracking: expected 'ise' or 'itae', got {c['tracking']!r}")
    for k in ("w_position", "w_attitude", "w_chatter", "w_effort", "w_adapt", "w_safety"):
        _num(f"cost.{k}", c[k], 0.0)
    if c["w_position"] + c["w_attitude"] <= 0:
        raise ConfigError("cost: w_position + w_attitude must be positive")
    _num("cost.e_safe", c["e_safe"], 0.0, lo_open=True)
    _num("cost.a_safe", c["a_safe"], 0.0, 1.5, lo_open=True)
    _num("cost.chatter_from", c["chatter_from"], 0.0)
    _num("cost.chatter_cap", c["chatter_cap"], 0.0)
    _num("cost.dual_rate", c["dual_rate"], 0.0)
    _num("cost.term_cap", c["term_cap"], 0.0)
    if 0 < c["term_cap"] < 1:
        raise ConfigError(f"cost.term_cap: 0 (off) or at least 1 (the paper's level), got {c['term_cap']:g}")
    if c["dual_rate"] > 0 and not (c["chatter_cap"] > 0 and c["w_chatter"] > 0):
        raise ConfigError(
            "cost.dual_rate: needs cost.chatter_cap > 0 (the constraint) and "
            "cost.w_chatter > 0 (the multiplier's starting value)"
        )
    for k in ("batch", "reuse", "val", "test"):
        _num(f"scenarios.{k}", sc[k], 1, integer=True)
    _num("scenarios.seed", sc["seed"], 0, integer=True)
    _num("optim.steps", o["steps"], 1, integer=True)
    _num("optim.lr", o["lr"], 0.0, lo_open=True)
    _num("optim.warmup", o["warmup"], 0, integer=True)
    _num("optim.clip", o["clip"], 0.0, lo_open=True)
    _num("optim.val_every", o["val_every"], 1, integer=True)
    _num("optim.checkpoint_every", o["checkpoint_every"], 1, integer=True)
    _num("optim.max_skip_share", o["max_skip_share"], 0.0, 1.0)
    _num("optim.rollback", o["rollback"], 0.0)
    if 0 < o["rollback"] <= 1:
        raise ConfigError(f"optim.rollback: 0 (off) or a factor above 1, got {o['rollback']:g}")
    if o["gradient"] not in ("reverse", "forward"):
        raise ConfigError(f"optim.gradient: expected 'reverse' or 'forward', got {o['gradient']!r}")
    if o["surrogate"] not in surrogates.MODES:
        raise ConfigError(
            f"optim.surrogate: expected one of {', '.join(surrogates.MODES)}, got {o['surrogate']!r}"
        )
    hz = o["horizons"]
    if not (isinstance(hz, list) and hz and all(isinstance(h, list) and len(h) == 2 for h in hz)):
        raise ConfigError(f"optim.horizons: expected [[from_step, seconds], ...], got {hz!r}")
    if hz[0][0] != 0 or any(b[0] <= a[0] for a, b in zip(hz, hz[1:])):
        raise ConfigError("optim.horizons: steps must start at 0 and increase")
    for i, (_, T) in enumerate(hz):
        _num(f"optim.horizons[{i}]", T, 0.0, lo_open=True)
        if c["chatter_from"] >= T:
            raise ConfigError(
                f"cost.chatter_from: {c['chatter_from']:g} s must be below every "
                f"training horizon (optim.horizons[{i}] is {T:g} s)"
            )
    _num("eval.T", out["eval"]["T"], 0.0, lo_open=True)
    long_T = _num("eval.long_T", out["eval"]["long_T"], 0.0)
    if 0 < long_T < 2 * LONG_WINDOW:
        raise ConfigError(
            f"eval.long_T: 0 (no long-horizon check) or at least {2 * LONG_WINDOW:g} s (two "
            f"{LONG_WINDOW:g} s windows), got {long_T:g}"
        )
    _num("eval.long_starts", out["eval"]["long_starts"], 1, integer=True)
    b = out["baseline"]
    if b["method"] not in ("cmaes", "tpe", "none"):
        raise ConfigError(f"baseline.method: expected 'cmaes', 'tpe' or 'none', got {b['method']!r}")
    _num("baseline.sigma0", b["sigma0"], 0.0, lo_open=True)
    _num("baseline.popsize", b["popsize"], 0, integer=True)
    if b["popsize"] == 1:
        raise ConfigError("baseline.popsize: 0 (CMA's default) or at least 2, got 1")
    _num("baseline.batch", b["batch"], 0, integer=True)
    r = out["robust"]
    if r["mode"] not in ("none", "cvar", "minmax"):
        raise ConfigError(f"robust.mode: expected 'none', 'cvar' or 'minmax', got {r['mode']!r}")
    _num("robust.alpha", r["alpha"], 0.0, 1.0)
    if r["alpha"] >= 1.0:
        raise ConfigError(
            f"robust.alpha: must be below 1 (the share of scenarios below the tail), got {r['alpha']:g}"
        )
    _num("robust.every", r["every"], 1, integer=True)
    _num("robust.pool", r["pool"], 1, integer=True)
    _num("robust.attack_steps", r["attack_steps"], 1, integer=True)
    _num("robust.weight", r["weight"], 0.0, 1.0)
    if not isinstance(r["set"], str):
        raise ConfigError(f'robust.set: expected a file name or "", got {r["set"]!r}')
    from ..robust.costs import COSTS

    if r["attack_cost"] not in ("tuning", *COSTS):
        raise ConfigError(
            f"robust.attack_cost: expected 'tuning' or one of {', '.join(COSTS)}, got {r['attack_cost']!r}"
        )
    if r["select"] not in ("val", "attack"):
        raise ConfigError(f"robust.select: expected 'val' or 'attack', got {r['select']!r}")
    _num("robust.slack", r["slack"], 0.0)
    if 0 < r["slack"] < 1:
        raise ConfigError(f"robust.slack: 0 (off) or a factor of at least 1, got {r['slack']:g}")
    _num("robust.val_starts", r["val_starts"], 1, integer=True)
    _num("robust.val_iters", r["val_iters"], 1, integer=True)
    if r["method"] not in ("gradient", "cmaes"):
        raise ConfigError(f"robust.method: expected 'gradient' or 'cmaes', got {r['method']!r}")
    if r["method"] == "cmaes" and r["mode"] != "minmax":
        raise ConfigError(
            f"robust.method = 'cmaes' searches the min-max: robust.mode must be 'minmax', got {r['mode']!r}"
        )
    _num("robust.sigma0", r["sigma0"], 0.0, lo_open=True)
    _num("robust.popsize", r["popsize"], 0, integer=True)
    if r["popsize"] == 1:
        raise ConfigError("robust.popsize: 0 (CMA's default) or at least 2, got 1")
    _num("robust.attack_starts", r["attack_starts"], 1, integer=True)
    _num("robust.penalty", r["penalty"], 0.0)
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
