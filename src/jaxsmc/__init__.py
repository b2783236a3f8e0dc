"""jaxsmc: a differentiable, batched JAX simulator of a quadrotor under adaptive super-twisting
sliding-mode control (ASTITSMC and its linear and terminal variants), built for gain tuning.

The stage contracts: :mod:`jaxsmc.contracts`. The subpackages: :mod:`jaxsmc.dynamics` (plants,
actuators, disturbances, noise), :mod:`jaxsmc.control` (references, gains, surfaces, switching
laws, controllers), :mod:`jaxsmc.sim` (config, integrators, rollout, metrics), :mod:`jaxsmc.batch`
(scenarios, evaluation, benchmarks), :mod:`jaxsmc.tuner` (gain tuning), :mod:`jaxsmc.robust`
(worst-case search), :mod:`jaxsmc.airframe`, :mod:`jaxsmc.export`, :mod:`jaxsmc.distributed`,
:mod:`jaxsmc.workflows` and :mod:`jaxsmc.cli`.
Here: the subpackages and the few names a session starts with.
"""

from . import batch, contracts, control, dynamics, sim, tuner, workflows
from ._version import __version__
from .control import Cascade, ControllerParams, ControllerState, Gains
from .dynamics import PlantParams
from .sim import (
    Config,
    ConfigError,
    Metrics,
    Result,
    SimSettings,
    Trajectory,
    build,
    load,
    simulate,
)
from .sim.rollout import rollout

__all__ = [
    "Cascade",
    "Config",
    "ConfigError",
    "ControllerParams",
    "ControllerState",
    "Gains",
    "Metrics",
    "PlantParams",
    "Result",
    "SimSettings",
    "Trajectory",
    "__version__",
    "batch",
    "build",
    "contracts",
    "control",
    "dynamics",
    "load",
    "rollout",
    "simulate",
    "sim",
    "tuner",
    "workflows",
]
