"""A new airframe as a short file: start gains scaled to its bandwidth (:mod:`.start`), identified
parameter sets of ``drone-models`` (:mod:`.drone_models`) and the starting file that
``jaxsmc airframe init`` writes (:mod:`.init`)."""

from .drone_models import from_drone_models, load_drone_models
from .init import airframe_file, write_airframe
from .start import scale_gains, start_gains

__all__ = [
    "airframe_file",
    "from_drone_models",
    "load_drone_models",
    "scale_gains",
    "start_gains",
    "write_airframe",
]
