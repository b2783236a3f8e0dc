r"""The stage contracts: one base class per kind of stage of a rollout, each method with its
arguments, shapes and returns, and the optional behaviour as the base class's defaults.

A stage is a static object (usually a frozen dataclass: hashable, so ``jit`` treats it as part
of the program) whose methods are pure functions. ``*batch`` below is the scenario batch (no axis
for one scenario); ``ops`` (:class:`~jaxsmc.control.surrogates.Ops`) chooses exact
discontinuities or surrogates with smooth derivatives. Every plug-in derives from the base of
its kind; :func:`jaxsmc.registry.register` checks it against that base (:func:`missing`) and
names what a malformed one lacks.

================  =============================  ===============================================
kind              base                           built in
================  =============================  ===============================================
plant             :class:`Plant`                 eq. (1) quadrotor, rigid body
actuator          :class:`Actuator`              ideal, rotors
controller        :class:`Controller`            sliding mode (eqs. 3-14), cascaded PID
surface           :class:`Surface`               ITSMC, LSMC, TSMC (eqs. 5-10)
switching law     :class:`SwitchingLaw`          adaptive super-twisting (eqs. 11-14)
disturbance       :class:`Disturbance`           :mod:`jaxsmc.dynamics.disturbances`
disturbance kind  :class:`DisturbanceKind`       ``[disturbance] kind = "sine"`` (the paper's)
adjoint           :class:`Adjoint`               :mod:`jaxsmc.sim.adjoint`
================  =============================  ===============================================
"""

from ._stage import EQ1_LAYOUT, Stage, missing, required
from .actuator import Actuator
from .adjoint import Adjoint
from .controller import Controller, ControlOutput
from .disturbance import Disturbance, DisturbanceKind
from .plant import Plant
from .sliding import Surface, SwitchingLaw

__all__ = [
    "EQ1_LAYOUT",
    "Actuator",
    "Adjoint",
    "ControlOutput",
    "Controller",
    "Disturbance",
    "DisturbanceKind",
    "Plant",
    "Stage",
    "Surface",
    "SwitchingLaw",
    "missing",
    "required",
]
