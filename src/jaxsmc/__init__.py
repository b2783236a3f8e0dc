"""jaxsmc: a differentiable, batched JAX simulator of a quadrotor under adaptive super-twisting
sliding-mode control (ASTITSMC and its linear and terminal variants), built for gain tuning."""

from . import (disturbances, evaluate, integrators, metrics, plant, references, reparam, scenarios,
               summary, surfaces, surrogates, switching, tuning)
from .config import Config, ConfigError, SimSettings, build, load
from .controller import Cascade, ControllerParams, ControllerState
from .gains import Gains
from .metrics import Metrics
from .plant import PlantParams, dynamics
from .rollout import Result, Trajectory, rollout, simulate

__all__ = [
    "Cascade", "Config", "ConfigError", "ControllerParams", "ControllerState", "Gains", "Metrics",
    "PlantParams", "Result", "SimSettings", "Trajectory", "build", "disturbances", "dynamics",
    "evaluate", "integrators", "load", "metrics", "plant", "references", "reparam", "rollout",
    "scenarios", "simulate", "summary", "surfaces", "surrogates", "switching", "tuning",
]
__version__ = "0.1.0"
