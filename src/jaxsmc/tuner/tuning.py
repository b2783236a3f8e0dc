"""Gain tuning by gradient descent through the closed loop (the main job of jaxsmc), in one
namespace: the names of :mod:`jaxsmc.tuner.config` (the tuning config), :mod:`~jaxsmc.tuner.cost`
(the cost, its normalisers and the chattering multiplier), :mod:`~jaxsmc.tuner.run` (:class:`Run`,
a run's context and training gradient), :mod:`~jaxsmc.tuner.loop` (the optimiser, :class:`TrainState`,
:func:`train_step` and :func:`train`), :mod:`~jaxsmc.tuner.baselines` (the CMA-ES and TPE baselines),
:mod:`~jaxsmc.tuner.robust_es` (the CMA-ES min-max, :func:`cmaes_minmax`) and
:mod:`~jaxsmc.tuner.report` (the held-out comparison, gains file and report).
"""

from . import reparam as R  # noqa: F401  (``tuning.R``, as the single module offered it)
from .baselines import cmaes_baseline, run_baseline, tpe_baseline
from .config import DEFAULTS, SCHEMA, TuneConfig, TuningError, base_raw, default_config, updated, validate
from .cost import better, chatter_estimate, dual_step, make_cost, normalizers, soft_cap
from .loop import (
    HISTORY,
    Gradient,
    Log,
    TrainState,
    after_validation,
    gain_values,
    init_state,
    lr_scale,
    make_optimizer,
    reset_moments,
    train,
    train_step,
    with_best,
)
from .report import gains_toml, heldout, heldout_markdown, report_markdown
from .robust_es import cmaes_minmax
from .run import Run

__all__ = [
    "DEFAULTS",
    "HISTORY",
    "SCHEMA",
    "Gradient",
    "Log",
    "Run",
    "TrainState",
    "TuneConfig",
    "TuningError",
    "after_validation",
    "base_raw",
    "better",
    "chatter_estimate",
    "cmaes_baseline",
    "cmaes_minmax",
    "default_config",
    "dual_step",
    "gain_values",
    "gains_toml",
    "heldout",
    "heldout_markdown",
    "init_state",
    "lr_scale",
    "make_cost",
    "make_optimizer",
    "normalizers",
    "report_markdown",
    "reset_moments",
    "run_baseline",
    "soft_cap",
    "tpe_baseline",
    "train",
    "train_step",
    "updated",
    "validate",
    "with_best",
]
