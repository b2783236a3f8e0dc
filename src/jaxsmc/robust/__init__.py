"""Robustness as a job of its own: the bounded disturbance set and its projection
(:mod:`~jaxsmc.robust.sets`), the attack costs (:mod:`~jaxsmc.robust.costs`), the search for the
worst scenarios by projected gradient ascent, random search and CMA-ES
(:mod:`~jaxsmc.robust.attack`) and their export as TOML (:mod:`~jaxsmc.robust.export`)."""

from . import attack, costs, export, sets
from .attack import METHODS, AttackInterrupted, Context, Worst, cmaes_attack, gradient_attack, random_attack
from .sets import DisturbanceSet, Point, load_set, project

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
    "sets",
]
