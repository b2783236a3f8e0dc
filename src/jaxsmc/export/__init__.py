"""Gains that leave the simulator as code: the controller step as C99 (:mod:`.c`)."""

from .c import STATE_SIZE, c_state, check_exportable, export_c, reference_samples, replay_jax

__all__ = ["STATE_SIZE", "c_state", "check_exportable", "export_c", "reference_samples", "replay_jax"]
