"""The built configuration: :func:`build` turns a validated raw dict (:func:`jaxsmc.sim.config.load`)
into a :class:`Config`, the pytree a rollout takes (stages static, parameters as leaves, float32 or
float64), with its static :class:`SimSettings` and the scenario families' :class:`ScenarioScale`.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import numpy as np

from .._pytree import Array, pytree_dataclass
from ..control import references
from ..control.gains import Gains
from ..control.surrogates import EXACT, Ops
from ..dynamics import actuators as _actuators
from ..dynamics import plant as _plant
from .config import _stage, check_tv_from, horizon_steps, substeps
from .metrics import MetricParams


@pytree_dataclass
class ScenarioScale:
    """How scenario families scale to an airframe (``[scale]``, :mod:`jaxsmc.batch.scenarios`):
    position offsets by ``length``, translational disturbances by ``accel``, attitude
    disturbances by ``ang_accel`` (all 1 in the paper preset)."""

    length: Array | float
    accel: Array | float
    ang_accel: Array | float


@dataclasses.dataclass(frozen=True)
class SimSettings:
    """Static simulation settings: controller sample period ``dt`` (s), number of samples
    ``n_steps``, integrator name, plant steps per sample ``substeps`` (the plant integrates with
    ``dt / substeps``, the command held), the measurement ``delay`` in samples and the
    ``tilt_bound`` (degrees; 0: none) past which a rollout counts as diverged."""

    dt: float
    n_steps: int
    integrator: str = "rk4"
    substeps: int = 1
    delay: int = 0
    tilt_bound: float = 0.0
    sensing_delay_max: float = 0.0  # s: the largest per-scenario Config.sensing_delay (a family's bound)

    @property
    def T(self) -> float:
        return self.dt * self.n_steps


@pytree_dataclass(static=("sim", "controller", "model", "actuator", "ops"))
class Config:
    """Everything a rollout needs: the stages (static objects) and their parameters (leaves).

    Stages: ``controller`` (:mod:`jaxsmc.control.base`), ``model`` the plant
    (:mod:`jaxsmc.dynamics.plant`), ``actuator`` (:mod:`jaxsmc.dynamics.actuators`). Leaves:
    ``plant`` the true plant's parameters; ``nominal`` (defaults to ``plant``) the model the
    controller uses; ``actuator_params`` the true actuator's and ``nominal_actuator`` (defaults
    to ``actuator_params``) what the controller's limits assume; ``gains`` the controller's
    gains; ``controller_leaves`` its own parameters (``Controller.build_params``: the
    sliding-mode cascade's command-filter ``wn``); ``x0``, ``reference``, ``disturbance``,
    ``metrics``, ``divergence_bound``;
    ``noise`` (a :class:`~jaxsmc.dynamics.disturbances.MeasurementNoise` or None) corrupts what
    the controller sees; ``sensing_delay`` (s, per scenario, or None; at most
    ``sim.sensing_delay_max``) delays it on top of ``sim.delay``. Static: ``sim``; ``ops``
    chooses exact laws or differentiable surrogates (:mod:`jaxsmc.control.surrogates`). How a
    rollout is differentiated is not part of the config: it is the ``adjoint`` passed to
    :func:`~jaxsmc.sim.rollout.rollout`.
    """

    plant: Any
    gains: Gains
    x0: Array
    reference: Any
    disturbance: Any
    metrics: MetricParams
    divergence_bound: Array
    sim: SimSettings
    controller: Any
    model: Any = _plant.Quadrotor()
    actuator: Any = _actuators.Ideal()
    actuator_params: Any = ()
    controller_leaves: Any = ()
    nominal: Any = None
    nominal_actuator: Any = None
    noise: Any = None
    sensing_delay: Any = None
    scale: ScenarioScale = ScenarioScale(1.0, 1.0, 1.0)
    ops: Ops = EXACT

    @property
    def surface(self) -> str | None:
        """The sliding surface's name (None for a controller without one)."""
        return self.controller.surface

    def controller_params(self):
        """What the controller knows (its ``params(cfg)``)."""
        return self.controller.params(self)


def build(raw: dict, dtype=None) -> Config:
    """Build a :class:`Config` from a validated raw dict, with leaves of ``dtype`` (default: float64
    when x64 is enabled, else float32)."""
    if dtype is None:
        dtype = np.float64 if jax.dtypes.canonicalize_dtype(np.float64) == np.float64 else np.float32
    arr = lambda v: np.asarray(v, dtype=dtype)  # noqa: E731
    p, s, r = raw["plant"], raw["sim"], raw["reference"]
    ref_cls = references.REFERENCES[r["kind"]]
    actuator = _stage(raw, "actuator")
    model = _stage(raw, "plant")
    controller = _stage(raw, "controller")
    return Config(
        plant=model.build_params(p, dtype),
        gains=Gains({k: arr(v) for k, v in raw["gains"].items()}),
        x0=arr(s["x0"]),
        reference=ref_cls(**{k: arr(v) for k, v in r.items() if k != "kind"}),
        disturbance=_stage(raw, "disturbance").build(
            {k: v for k, v in raw["disturbance"].items() if k != "kind"}, arr
        ),
        metrics=MetricParams(**{k: arr(v) for k, v in raw["metrics"].items()}),
        divergence_bound=arr(raw["termination"]["divergence_bound"]),
        sim=SimSettings(
            dt=s["dt"],
            n_steps=round(s["T"] / s["dt"]),
            integrator=s["integrator"],
            substeps=substeps(s),
            delay=s["delay"],
            tilt_bound=raw["termination"]["tilt_bound"],
        ),
        controller=controller.from_config(raw["controller"]),
        controller_leaves=controller.build_params(raw["controller"], dtype),
        model=model,
        actuator=actuator.from_config(raw["actuator"]),
        scale=ScenarioScale(**{k: arr(v) for k, v in raw["scale"].items()}),
        actuator_params=actuator.build_params(raw["actuator"], dtype),
    )


def with_horizon(cfg: Config, T: float, tv_from: float | None = None) -> Config:
    """``cfg`` over a horizon of ``T`` s (and, given ``tv_from``, with the chattering index counted
    from ``tv_from`` s): the built config with those fields replaced, checked as
    :func:`~jaxsmc.sim.config.validate` checks them; what :func:`build` makes of the same raw
    config with ``sim.T`` (and ``metrics.tv_from``) set."""
    sim = dataclasses.replace(cfg.sim, n_steps=horizon_steps(cfg.sim.dt, T))
    metrics = cfg.metrics
    if tv_from is not None:
        metrics = dataclasses.replace(metrics, tv_from=np.asarray(tv_from, cfg.x0.dtype))
    check_tv_from(float(metrics.tv_from), T)
    return dataclasses.replace(cfg, sim=sim, metrics=metrics)
