"""Gain tuning: the bounded reparameterisation, the tuning config, the cost, a run's context, the
optax loop, the gradient-free baseline, the robust losses and the CMA-ES min-max search, and the
report; :mod:`jaxsmc.tuner.tuning` holds all their
names in one namespace."""

from . import baselines, config, cost, loop, reparam, report, robust, robust_es, run, tuning

__all__ = [
    "baselines",
    "config",
    "cost",
    "loop",
    "reparam",
    "report",
    "robust",
    "robust_es",
    "run",
    "tuning",
]
