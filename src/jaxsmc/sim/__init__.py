"""One closed-loop run: configuration, integrators, the rollout and its metrics."""

from . import built, config, integrators, metrics, rollout
from .built import Config, SimSettings, build
from .config import ConfigError, load
from .metrics import Metrics
from .rollout import Result, Trajectory, simulate

__all__ = [
    "Config",
    "ConfigError",
    "Metrics",
    "Result",
    "SimSettings",
    "Trajectory",
    "build",
    "built",
    "config",
    "integrators",
    "load",
    "metrics",
    "rollout",
    "simulate",
]
