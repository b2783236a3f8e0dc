"""Robustness as a job of its own: the bounded disturbance set and its projection
(:mod:`~jaxsmc.robust.sets`; as TOML, :mod:`~jaxsmc.robust.set_toml`), the attack costs
(:mod:`~jaxsmc.robust.costs`), the search for the worst scenarios by projected gradient ascent,
random search and CMA-ES (:mod:`~jaxsmc.robust.attack`) and their export as TOML
(:mod:`~jaxsmc.robust.export`)."""

from . import attack, costs, export, set_toml, sets
from .attack import METHODS, AttackInterrupted, Context, Worst, cmaes_attack, gradient_attack, random_attack
from .set_toml import load_set
from .sets import DisturbanceSet, Point, project

__all__ = [
    "METHODS",
    "AttackInterrupted",
    "Context",
    "DisturbanceSet",
    "Point",
    "Worst",
    "attack",
    "cmaes_attack",
    "costs",
    "export",
    "gradient_attack",
    "load_set",
    "project",
    "random_attack",
    "set_toml",
    "sets",
]
