"""The tuning config: one frozen class per section (:class:`Base`, :class:`Tune`, ...,
:class:`Robust`; each field with its default and its :class:`~jaxsmc._schema.Field`, the schema of
the simulator config's fields too, read off as :data:`SCHEMA` and :data:`DEFAULTS`), the whole
config :class:`TuneConfig` (``tc.optim.steps``), :func:`validate` (TOML tables in, a
:class:`TuneConfig` out: fills the defaults, checks every field and the rules between them and
names the one that is wrong), :func:`updated` (a changed copy, validated again), the packaged
default (:func:`default_config`), the simulator config a tuning config starts from
(:func:`base_raw`) and its tuned parameters (:func:`tuned_params`).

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
import dataclasses
import tomllib
from importlib import resources
from typing import Any

from .._schema import Field, check_value, did_you_mean, freeze, thaw
from ..batch import families
from ..batch.long_horizon import WINDOW as LONG_WINDOW
from ..control import surrogates
from ..sim.config import ConfigError, load, tunable_specs
from . import reparam as R


def _f(default, spec: Field) -> Any:
    """A section field: its default and its schema."""
    if isinstance(default, dict):
        return dataclasses.field(default_factory=lambda: dict(default), metadata={"spec": spec})
    return dataclasses.field(default=default, metadata={"spec": spec})


def _real(default: float, lo=None, hi=None, lo_open=False) -> Any:
    return _f(float(default), Field("real", lo, hi, lo_open))


def _int(default: int, lo: int) -> Any:
    return _f(default, Field("int", lo))


def _one_of(default: str, *choices: str) -> Any:
    return _f(default, Field("str", choices=choices))


def _text(default: str) -> Any:
    return _f(default, Field("text"))


@dataclasses.dataclass(frozen=True)
class Base:
    """``[base]``: the simulator config tuned."""

    preset: str = _text("paper")
    surface: str = _text("itsmc")
    set: tuple[str, ...] = _f((), Field("list"))
    gains: str = _text("")


@dataclasses.dataclass(frozen=True)
class Tune:
    """``[tune]``: the tuned parameters and their bounds (name -> ``(lo, hi)``)."""

    params: tuple[str, ...] = _f(("lam1", "lam2", "gam1", "gam2", "eps", "tau"), Field("list"))
    bounds: dict[str, tuple[float, float]] = _f({}, Field("table"))


@dataclasses.dataclass(frozen=True)
class Scenarios:
    """``[scenarios]``: the scenario family, its seed, and the split sizes."""

    family: str = _text("mixed")
    seed: int = _int(0, 0)
    batch: int = _int(32, 1)
    reuse: int = _int(2, 1)
    val: int = _int(64, 1)
    test: int = _int(256, 1)


@dataclasses.dataclass(frozen=True)
class Cost:
    """``[cost]``: the weights and caps of :mod:`jaxsmc.tuner.cost`."""

    tracking: str = _one_of("itae", "ise", "itae")
    w_position: float = _real(1.0, 0.0)
    w_attitude: float = _real(0.25, 0.0)
    w_chatter: float = _real(0.5, 0.0)
    w_effort: float = _real(0.0, 0.0)
    w_adapt: float = _real(0.0, 0.0)
    w_safety: float = _real(1.0, 0.0)
    e_safe: float = _real(1.5, 0.0, lo_open=True)
    a_safe: float = _real(0.8, 0.0, 1.5, lo_open=True)
    chatter_from: float = _real(1.0, 0.0)
    chatter_cap: float = _real(0.0, 0.0)
    dual_rate: float = _real(0.0, 0.0)
    term_cap: float = _real(10.0, 0.0)


@dataclasses.dataclass(frozen=True)
class Optim:
    """``[optim]``: the optimiser and loop of :mod:`jaxsmc.tuner.loop`; ``horizons``: ``(from_step,
    seconds)`` pairs."""

    steps: int = _int(100, 1)
    lr: float = _real(0.05, 0.0, lo_open=True)
    warmup: int = _int(5, 0)
    clip: float = _real(1.0, 0.0, lo_open=True)
    horizons: tuple[tuple[int, float], ...] = _f(((0, 2.0), (40, 4.0)), Field("list"))
    val_every: int = _int(10, 1)
    checkpoint_every: int = _int(10, 1)
    max_skip_share: float = _real(0.5, 0.0, 1.0)
    rollback: float = _real(3.0, 0.0)
    gradient: str = _one_of("reverse", "reverse", "forward")
    surrogate: str = _one_of("ste", *surrogates.MODES)


@dataclasses.dataclass(frozen=True)
class Eval:
    """``[eval]``: the evaluation horizon and the long-horizon check."""

    T: float = _real(20.0, 0.0, lo_open=True)
    long_T: float = _real(0.0, 0.0)
    long_starts: int = _int(8, 1)


@dataclasses.dataclass(frozen=True)
class Baseline:
    """``[baseline]``: the gradient-free baseline of :mod:`jaxsmc.tuner.baselines`."""

    method: str = _one_of("cmaes", "cmaes", "tpe", "none")
    sigma0: float = _real(0.5, 0.0, lo_open=True)
    popsize: int = _int(0, 0)
    batch: int = _int(0, 0)


@dataclasses.dataclass(frozen=True)
class Robust:
    """``[robust]``: the robust cost, selection and min-max search (:mod:`jaxsmc.tuner.robust`,
    :mod:`jaxsmc.tuner.robust_es`)."""

    mode: str = _one_of("none", "none", "cvar", "minmax")
    alpha: float = _real(0.75, 0.0, 1.0)
    every: int = _int(10, 1)
    pool: int = _int(32, 1)
    attack_steps: int = _int(3, 1)
    weight: float = _real(0.5, 0.0, 1.0)
    set: str = _text("")
    attack_cost: str = _text("tuning")
    select: str = _one_of("val", "val", "attack")
    slack: float = _real(1.1, 0.0)
    val_starts: int = _int(64, 1)
    val_iters: int = _int(4, 1)
    method: str = _one_of("gradient", "gradient", "cmaes")
    sigma0: float = _real(0.2, 0.0, lo_open=True)
    popsize: int = _int(0, 0)
    attack_starts: int = _int(64, 1)
    penalty: float = _real(20.0, 0.0)


@dataclasses.dataclass(frozen=True)
class TuneConfig:
    """A validated tuning config (:func:`validate`): one frozen section object per ``[section]``,
    read as ``tc.optim.steps``. A changed config is a new one, :func:`updated` (validated again)."""

    base: Base = dataclasses.field(default_factory=Base)
    tune: Tune = dataclasses.field(default_factory=Tune)
    scenarios: Scenarios = dataclasses.field(default_factory=Scenarios)
    cost: Cost = dataclasses.field(default_factory=Cost)
    optim: Optim = dataclasses.field(default_factory=Optim)
    eval: Eval = dataclasses.field(default_factory=Eval)
    baseline: Baseline = dataclasses.field(default_factory=Baseline)
    robust: Robust = dataclasses.field(default_factory=Robust)

    def to_dict(self) -> dict[str, dict[str, Any]]:
        """The config as TOML's nested tables (every field, lists for tuples): what ``config.toml``
        of a run holds; :func:`validate` of it gives this config back."""
        return {
            sec: {f.name: thaw(getattr(getattr(self, sec), f.name)) for f in dataclasses.fields(cls)}
            for sec, cls in SECTIONS.items()
        }


SECTIONS: dict[str, Any] = {
    "base": Base,
    "tune": Tune,
    "scenarios": Scenarios,
    "cost": Cost,
    "optim": Optim,
    "eval": Eval,
    "baseline": Baseline,
    "robust": Robust,
}
"""The section classes by section name, in a config's order."""

SCHEMA: dict[str, dict[str, Field]] = {
    sec: {f.name: f.metadata["spec"] for f in dataclasses.fields(cls)} for sec, cls in SECTIONS.items()
}
"""Every field of a tuning config (the one :class:`~jaxsmc._schema.Field` schema of the simulator
config too), read off the section classes; a ``list`` or ``table`` field's items are checked by
:func:`validate`'s rules."""

DEFAULTS: dict[str, dict[str, Any]] = TuneConfig().to_dict()
"""The value of every field a tuning config leaves out, as TOML tables."""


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
    from ..sim.files import parse_value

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


def default_config() -> TuneConfig:
    """The packaged default tuning config (``presets/tune_default.toml``), validated."""
    return validate(
        tomllib.loads(resources.files("jaxsmc").joinpath("presets", "tune_default.toml").read_text())
    )


def _unknown(sec: str, key: str) -> ConfigError:
    return ConfigError(
        f"unknown key {sec}.{key!r}{did_you_mean(key, SCHEMA[sec])}; known keys: {', '.join(SCHEMA[sec])}"
    )


def validate(raw: dict) -> TuneConfig:
    """Fill defaults and check a tuning config (TOML's nested tables) against :data:`SCHEMA` and
    the rules between fields; errors name the dotted field (and the nearest known key of a misspelt
    one). Returns the frozen :class:`TuneConfig`."""
    for sec, table in raw.items():
        if sec not in SCHEMA:
            raise ConfigError(
                f"unknown section [{sec}]{did_you_mean(sec, SCHEMA)}; known: {', '.join(SCHEMA)}"
            )
        for k in table:
            if k not in SCHEMA[sec]:
                raise _unknown(sec, k)
    sections = {}
    for sec, fields in SCHEMA.items():
        given = raw.get(sec, {})
        values = {
            k: freeze(check_value(f"{sec}.{k}", field, copy.deepcopy(given.get(k, DEFAULTS[sec][k]))))
            for k, field in fields.items()
        }
        sections[sec] = SECTIONS[sec](**values)
    tc = TuneConfig(**sections)
    _check_rules(tc)
    return tc


def updated(tc: TuneConfig, **sections: dict) -> TuneConfig:
    """``tc`` with some fields changed (``updated(tc, optim={"steps": 4})``), validated again."""
    raw = tc.to_dict()
    for sec, fields in sections.items():
        if sec not in SCHEMA:
            raise ConfigError(
                f"unknown section [{sec}]{did_you_mean(sec, SCHEMA)}; known: {', '.join(SCHEMA)}"
            )
        raw[sec].update(fields)
    return validate(raw)


def _check_rules(tc: TuneConfig) -> None:
    """The rules between fields of a config whose fields are each valid."""
    sc, c, o = tc.scenarios, tc.cost, tc.optim
    raw = base_raw(tc)  # the base config must load
    tuned_params(tc, raw)  # and name the tuned gains of its controller
    if c.w_position + c.w_attitude <= 0:
        raise ConfigError("cost: w_position + w_attitude must be positive")
    if 0 < c.term_cap < 1:
        raise ConfigError(f"cost.term_cap: 0 (off) or at least 1 (the paper's level), got {c.term_cap:g}")
    if c.dual_rate > 0 and not (c.chatter_cap > 0 and c.w_chatter > 0):
        raise ConfigError(
            "cost.dual_rate: needs cost.chatter_cap > 0 (the constraint) and "
            "cost.w_chatter > 0 (the multiplier's starting value)"
        )
    if 0 < o.rollback <= 1:
        raise ConfigError(f"optim.rollback: 0 (off) or a factor above 1, got {o.rollback:g}")
    hz = o.horizons
    if not (hz and all(isinstance(h, tuple) and len(h) == 2 for h in hz)):
        raise ConfigError(f"optim.horizons: expected [[from_step, seconds], ...], got {thaw(hz)!r}")
    if hz[0][0] != 0 or any(b[0] <= a[0] for a, b in zip(hz, hz[1:])):
        raise ConfigError("optim.horizons: steps must start at 0 and increase")
    for i, (_, T) in enumerate(hz):
        check_value(f"optim.horizons[{i}]", SCHEMA["eval"]["T"], T)
        if c.chatter_from >= T:
            raise ConfigError(
                f"cost.chatter_from: {c.chatter_from:g} s must be below every "
                f"training horizon (optim.horizons[{i}] is {T:g} s)"
            )
    long_T = tc.eval.long_T
    if 0 < long_T < 2 * LONG_WINDOW:
        raise ConfigError(
            f"eval.long_T: 0 (no long-horizon check) or at least {2 * LONG_WINDOW:g} s (two "
            f"{LONG_WINDOW:g} s windows), got {long_T:g}"
        )
    if tc.baseline.popsize == 1:
        raise ConfigError("baseline.popsize: 0 (CMA's default) or at least 2, got 1")
    r = tc.robust
    if r.alpha >= 1.0:
        raise ConfigError(
            f"robust.alpha: must be below 1 (the share of scenarios below the tail), got {r.alpha:g}"
        )
    from ..robust.costs import COSTS

    if r.attack_cost not in ("tuning", *COSTS):
        raise ConfigError(
            f"robust.attack_cost: expected 'tuning' or one of {', '.join(COSTS)}, got {r.attack_cost!r}"
        )
    if 0 < r.slack < 1:
        raise ConfigError(f"robust.slack: 0 (off) or a factor of at least 1, got {r.slack:g}")
    if r.method == "cmaes" and r.mode != "minmax":
        raise ConfigError(
            f"robust.method = 'cmaes' searches the min-max: robust.mode must be 'minmax', got {r.mode!r}"
        )
    if r.popsize == 1:
        raise ConfigError("robust.popsize: 0 (CMA's default) or at least 2, got 1")
    if r.method == "cmaes" and r.pool > r.attack_starts * r.attack_steps:
        raise ConfigError(
            f"robust.pool: the CMA-ES search fills its pool from one attack of robust.attack_starts x "
            f"robust.attack_steps = {r.attack_starts * r.attack_steps} points, got {r.pool}"
        )
    if r.mode == "minmax" or r.select == "attack":
        from ..robust.set_toml import load_set

        load_set(r.set or None)
    families.check_airframe(families.load_spec(sc.family), raw)


def base_raw(tc: TuneConfig, T: float | None = None, train: bool = False) -> dict:
    """The resolved simulator config of a tuning config, at horizon ``T``; the training one
    (``train``) counts chattering from ``cost.chatter_from`` on."""
    b = tc.base
    over = list(b.set) + ([f"sim.T={T}"] if T is not None else [])
    if train and tc.cost.chatter_from > 0:
        over.append(f"metrics.tv_from={tc.cost.chatter_from}")
    return load(b.preset, surface=b.surface or None, overrides=over, gains_file=b.gains or None)


def tuned_params(tc: TuneConfig, raw: dict | None = None) -> tuple:
    """The tuned parameters (:func:`jaxsmc.tuner.reparam.make_params`) of ``tune.params`` and
    ``tune.bounds``, from the gain table of the base config's controller (``raw``: that config,
    :func:`base_raw` of ``tc``, when the caller has it already)."""
    raw = base_raw(tc) if raw is None else raw
    return R.make_params(tc.tune.params, tc.tune.bounds, tunable_specs(raw))


def controller_name(tc: TuneConfig, raw: dict | None = None) -> str:
    """What the tuned controller is called in the run's lines and files: ``base.surface``, or
    the controller kind of the base preset when that is empty (e.g. ``pid``); ``raw`` as in
    :func:`tuned_params`."""
    return tc.base.surface or (base_raw(tc) if raw is None else raw)["controller"]["kind"]
