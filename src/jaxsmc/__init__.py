"""jaxsmc: a differentiable, batched JAX simulator of a quadrotor under adaptive super-twisting
sliding-mode control (ASTITSMC and its linear and terminal variants), built for gain tuning."""

from . import disturbances, integrators, metrics, plant, references, surfaces, switching
from .config import Config, ConfigError, SimSettings, build, load
from .controller import Cascade, ControllerParams, ControllerState
from .gains import Gains
from .metrics import Metrics
from .plant import PlantParams, dynamics
from .rollout import Result, Trajectory, rollout, simulate

__all__ = [
    "Cascade", "Config", "ConfigError", "ControllerParams", "ControllerState", "Gains", "Metrics",
    "PlantParams", "Result", "SimSettings", "Trajectory", "build", "disturbances", "dynamics",
    "integrators", "load", "metrics", "plant", "references", "rollout", "simulate", "surfaces",
    "switching",
]
__version__ = "0.1.0"
