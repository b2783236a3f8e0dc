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

from __future__ import annotations

import inspect
from typing import Any, ClassVar, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ._schema import Field

EQ1_LAYOUT = ("x", "vx", "y", "vy", "z", "vz", "phi", "dphi", "theta", "dtheta", "psi", "dpsi")
"""Eq. (1)'s state layout, positions and Euler angles each followed by its rate: the layout of
the scenario families' start offsets (:meth:`Plant.offset_start`)."""


def required(f):
    """Mark a base-class method as one every stage of the kind must define."""
    f.__jaxsmc_required__ = True
    return f


def _is_placeholder(value) -> bool:
    func = value.__func__ if isinstance(value, (staticmethod, classmethod)) else value
    if isinstance(func, property):
        func = func.fget
    return getattr(func, "__jaxsmc_required__", False)


class Stage:
    """What every stage has: a ``name`` (an identifier, the key of its registry table and of
    ``kind = "..."`` in a config) and the members its kind requires (``REQUIRED``)."""

    name: ClassVar[str]
    REQUIRED: ClassVar[tuple[str, ...]] = ("name",)


def missing(obj, base: type[Stage]) -> list[str]:
    """The members of ``REQUIRED`` that ``obj`` (an instance of ``base``) leaves undefined: an
    attribute it has not set, or a method it has not overridden."""
    out = []
    for name in base.REQUIRED:
        value = inspect.getattr_static(obj, name, None)
        if value is None or _is_placeholder(value):
            out.append(name)
    return out


# --- plant --------------------------------------------------------------------------------------


class Plant(Stage):
    r"""A plant: :math:`\dot x = f(x, u, d, p)`.

    Required:

    * ``state_names`` (its state size :math:`n` is their number) and ``input_names`` (:math:`m`);
    * :meth:`rhs`, :meth:`observe` and ``tracked``, the six rows of :meth:`observe`'s output whose
      errors the controllers report, in channel order :math:`(x, y, z, \phi, \theta, \psi)`.

    Optional, with these defaults: ``x0_names`` (the layout of ``sim.x0``, of the scenario families'
    starts and of logged trajectories; default ``state_names``) with :meth:`initial_state` and
    :meth:`describe` between that layout and the state (default the identity); :meth:`project`
    after every integration step (identity); :meth:`vjp_rhs` (:meth:`rhs` itself); the
    ``[plant]`` section's schema ``fields`` / ``field_defaults`` and :meth:`build_params`; what the
    scenario families change: :meth:`scaled` (mass, inertia, drag; no default: it raises),
    :meth:`offset_start` and :meth:`rest_state`.
    """

    REQUIRED = ("name", "state_names", "input_names", "tracked", "rhs", "observe")

    state_names: ClassVar[tuple[str, ...]]
    input_names: ClassVar[tuple[str, ...]]
    tracked: ClassVar[tuple[int, ...]]
    fields: ClassVar[dict[str, Field]] = {}
    field_defaults: ClassVar[dict[str, Any]] = {}

    @required
    def rhs(self, x: jax.Array, u: jax.Array, d: jax.Array, params: Any) -> jax.Array:
        """The state derivative ``(n, *batch)`` of the state ``x (n, *batch)`` under the input
        ``u (m, *batch)`` and the disturbance ``d (6, *batch)`` (accelerations of the six
        channels), ``params`` the plant's parameter pytree."""
        raise NotImplementedError

    @required
    def observe(self, x: jax.Array) -> jax.Array:
        """What sensing sees of ``x``, ``(n_y, *batch)`` (measurement noise is added to it)."""
        raise NotImplementedError

    def vjp_rhs(self, x: jax.Array, u: jax.Array, d: jax.Array, params: Any) -> jax.Array:
        """:meth:`rhs` with a hand-written backward pass, where the plant has one (the adjoint
        chooses, :mod:`jaxsmc.sim.adjoint`); by default :meth:`rhs` itself."""
        return self.rhs(x, u, d, params)

    @property
    def x0_names(self) -> tuple[str, ...]:
        return self.state_names

    def initial_state(self, x0: jax.Array) -> jax.Array:
        """The state of a start ``x0`` given in the ``x0_names`` layout."""
        return x0

    def describe(self, x: jax.Array) -> jax.Array:
        """The state in the ``x0_names`` layout (logged trajectories, tilt checks)."""
        return x

    def project(self, x: jax.Array) -> jax.Array:
        """The state after an integration step, put back on its manifold (a unit quaternion)."""
        return x

    def build_params(self, section: dict, dtype) -> Any:
        """The parameter pytree of a validated ``[plant]`` section (default: none, ``()``)."""
        return ()

    def scaled(self, params: Any, mass: jax.Array, inertia: jax.Array, drag: jax.Array) -> Any:
        r"""The parameters of a scenario whose airframe differs from ``params``: the mass times
        :math:`1 + \delta_m` ``mass (*batch)``, the principal inertias times
        :math:`1 + \delta_J` ``inertia (3, *batch)``, the drag coefficients times
        :math:`1 + \delta_K` ``drag (6 or 1, *batch)`` (the ``model`` and ``airframe`` scenario
        families and the attacks' model mismatch). No default: a plant those families perturb
        defines it (the quadrotor's is :func:`jaxsmc.dynamics.quadrotor.scaled`)."""
        raise TypeError(
            f"plant {self.name!r} does not define scaled(params, mass, inertia, drag), which the "
            "model and airframe scenario families need"
        )

    def offset_start(self, x0: jax.Array, offset: jax.Array) -> jax.Array:
        """The start ``x0`` (``x0_names`` layout, ``(n0, *batch)``) moved by ``offset``
        ``(12, *batch)``, given in eq. (1)'s layout :data:`EQ1_LAYOUT` (the ``initial`` scenario
        family and the attacks' start offsets). The default adds each offset to the ``x0`` row of
        its name and needs all twelve names among ``x0_names``."""
        names = tuple(self.x0_names)
        missing = [n for n in EQ1_LAYOUT if n not in names]
        if missing:
            raise TypeError(f"plant {self.name!r}: offset_start needs x0_names rows {missing}; define it")
        if names == EQ1_LAYOUT:
            return x0 + offset
        rows = dict(zip(EQ1_LAYOUT, jnp.unstack(offset)))
        zero = jnp.zeros_like(offset[0])
        return x0 + jnp.stack([rows.get(n, zero) for n in names])

    def rest_state(self, position: jax.Array, yaw: jax.Array) -> jax.Array:
        """A start at rest and level at ``position (3, *batch)`` (m) with ``yaw (*batch)`` (rad),
        in the ``x0_names`` layout (the ``rest`` scenario family). The default sets the rows named
        ``x``, ``y``, ``z`` and ``psi`` and zeroes the others."""
        names = self.x0_names
        missing = [n for n in ("x", "y", "z", "psi") if n not in names]
        if missing:
            raise TypeError(f"plant {self.name!r}: rest_state needs x0_names rows {missing}; define it")
        rows = dict(zip(("x", "y", "z"), jnp.unstack(position)), psi=yaw)
        zero = jnp.zeros_like(yaw)
        return jnp.stack([rows.get(n, zero) for n in names])


# --- actuator -----------------------------------------------------------------------------------


class Actuator(Stage):
    r"""What turns the controller's command into the plant's input.

    Required: :meth:`init` and :meth:`step`. Optional, with identity defaults: :meth:`prepare`,
    :meth:`feed`, :meth:`realize`, :meth:`prepare_realized`, :meth:`thrust_range`,
    :meth:`with_hand_vjp`; the ``[actuator]`` section: ``fields``, ``field_defaults``,
    :meth:`validate`, :meth:`from_config` and :meth:`build_params`.
    """

    REQUIRED = ("name", "init", "step")

    fields: ClassVar[dict[str, Field]] = {}
    field_defaults: ClassVar[dict[str, Any]] = {}

    @required
    def init(self, u: jax.Array, params: Any) -> Any:
        """Its memory at :math:`t = 0` given the first command ``u (m, *batch)``."""
        raise NotImplementedError

    @required
    def step(
        self, state: Any, cmd: Any, params: Any, h: float, ops: Any = None
    ) -> tuple[jax.Array, Any, dict]:
        """``(u_plant (m, *batch), next state, info)``: the plant input held over the next plant
        step of ``h`` seconds, the next memory and a dict of named arrays logged with the
        trajectory (rotor speeds; a boolean ``saturated`` is counted by the metrics). ``cmd`` is
        what :meth:`prepare` made of the controller's command."""
        raise NotImplementedError

    def prepare(self, u: jax.Array, params: Any, ops: Any = None) -> Any:
        """What the actuator makes of a command, once per controller sample (the rotors:
        allocation, desaturation and speed commands); the command itself by default."""
        return u

    def realize(self, u: jax.Array, params: Any, ops: Any = None) -> jax.Array:
        """The input ``(m, *batch)`` a held command settles to, with the actuator's limits (no
        lag): what a saturation-aware controller compares its command with."""
        return u

    def prepare_realized(self, u: jax.Array, params: Any, ops: Any = None) -> tuple[Any, jax.Array]:
        """:meth:`prepare` and :meth:`realize` of one command (an actuator overrides it to share
        one allocation)."""
        return self.prepare(u, params, ops), self.realize(u, params, ops)

    def feed(self, plant_params: Any, info: dict) -> Any:
        r"""The plant parameters over the step given the step's ``info`` (the rotors set
        :math:`\Omega_r` of eq. 1); unchanged by default."""
        return plant_params

    def thrust_range(self, params: Any) -> tuple[Any, Any]:
        """The collective thrust ``(lo, hi)`` (N) the actuator can give; ``(0, inf)`` by default."""
        return 0.0, np.inf

    def with_hand_vjp(self, on: bool = True) -> Actuator:
        """The same actuator differentiated through its hand-written backward passes (``on``) or
        JAX's own derivatives; itself when it has none."""
        return self

    def validate(self, section: dict, raw: dict) -> None:
        """Cross-field checks of a ``[actuator]`` section (``raw``: the whole validated config);
        raises :class:`~jaxsmc._schema.ConfigError`."""

    def from_config(self, section: dict) -> Actuator:
        """The static instance a validated ``[actuator]`` section asks for (itself by default)."""
        return self

    def build_params(self, section: dict, dtype) -> Any:
        """The ``actuator_params`` pytree of a validated section (default: none, ``()``)."""
        return ()


# --- controller ---------------------------------------------------------------------------------


class ControlOutput(NamedTuple):
    """What a controller's :meth:`Controller.step` returns.

    * ``u``: the command handed to the actuator ``(m, *batch)``;
    * ``state``: the controller's next memory (a pytree);
    * ``signals``: named arrays ``(k, *batch)``, at least ``"e"``, the six tracking errors
      :math:`(x, y, z, \\phi, \\theta, \\psi)` ``(6, *batch)``;
    * ``actuator_cmd``: the actuator's command the controller already prepared from ``u``
      (:meth:`Actuator.prepare`, one allocation shared with its realised input), or None, and
      the rollout prepares it.
    """

    u: jax.Array
    state: Any
    signals: dict
    actuator_cmd: Any = None


class Controller(Stage):
    r"""A controller, in the ``init`` / ``step`` style of brax and MJX::

        params = ctrl.params(cfg)
        cs = ctrl.init(y0, t0, ref, params, ops)
        out = ctrl.step(cs, y, t, ref, params, dt, ops)   # ControlOutput

    ``y`` is what the controller sees of the plant (:meth:`Plant.observe` plus noise). Required:
    :meth:`gain_specs`, :meth:`from_config`, :meth:`params`, :meth:`init`, :meth:`step`. Optional:
    ``logged`` (signals kept in a stored trajectory; ``("e",)``), ``surface`` (the name of its
    sliding surface; None), :meth:`adaptive_gains` (none),
    the ``[controller]`` section's ``fields``, ``field_defaults``, :meth:`choices` and
    :meth:`validate`; its own parameters (``PARAMS``, none), leaves that a tuning changes like the
    gains but that are not gains of the channels (the sliding-mode cascade's command-filter
    :math:`\omega_n`): ``[controller]`` fields that :meth:`build_params` makes into a pytree
    (``Config.controller_leaves``).
    """

    REQUIRED = ("name", "gain_specs", "from_config", "params", "init", "step")

    fields: ClassVar[dict[str, Field]] = {}
    field_defaults: ClassVar[dict[str, Any]] = {}
    PARAMS: ClassVar[dict] = {}
    """Its own parameters: ``[controller]`` field name -> :class:`~jaxsmc.control.gains.GainSpec`
    (``bounds`` None: not tuned)."""

    def build_params(self, section: dict, dtype) -> Any:
        """The pytree of its ``PARAMS`` from a validated ``[controller]`` section (default: none,
        ``()``); a dataclass whose fields are the ``PARAMS`` names."""
        return ()

    @property
    def logged(self) -> tuple[str, ...]:
        """The signals kept in a stored trajectory (at least ``"e"``)."""
        return ("e",)

    @property
    def surface(self) -> str | None:
        """The name of its sliding surface (None for a controller without one)."""
        return None

    @required
    def gain_specs(self, section: dict) -> dict:
        """The ``[gains]`` table (name -> :class:`~jaxsmc.control.gains.GainSpec`) for a validated
        ``[controller]`` section."""
        raise NotImplementedError

    @required
    def from_config(self, section: dict) -> Controller:
        """The static instance a validated ``[controller]`` section asks for."""
        raise NotImplementedError

    @required
    def params(self, cfg: Any) -> Any:
        """What the controller knows of ``cfg`` (a pytree: gains, nominal model, limits)."""
        raise NotImplementedError

    @required
    def init(self, y: jax.Array, t: Any, ref: Any, params: Any, ops: Any = None) -> Any:
        """Its memory at time ``t`` for the measurement ``y``."""
        raise NotImplementedError

    @required
    def step(
        self, cs: Any, y: jax.Array, t: Any, ref: Any, params: Any, dt: float, ops: Any = None
    ) -> ControlOutput:
        """One sample of ``dt`` seconds from memory ``cs`` and measurement ``y``."""
        raise NotImplementedError

    def adaptive_gains(self, cs: Any) -> jax.Array | None:
        """The adaptive gains ``(6, *batch)`` the metrics report at the end of a rollout
        (``zeta1_end``), or None for a controller without any (the metrics then have none)."""
        return None

    def choices(self) -> dict[str, tuple[str, ...]]:
        """Choices of its string fields that depend on the registry (surfaces, laws)."""
        return {}

    def validate(self, section: dict, raw: dict) -> None:
        """Cross-field checks of a ``[controller]`` section; raises ``ConfigError``."""


# --- sliding surface and switching law ----------------------------------------------------------


class Surface(Stage):
    r"""A sliding surface on one group of three channels (arrays ``(3, *batch)``), with its own
    gains ``GAINS`` (name -> :class:`~jaxsmc.control.gains.GainSpec`).

    ``e`` is measured minus reference, ``de`` its rate, ``gains`` the
    :class:`~jaxsmc.control.gains.Gains` of the group's channels.
    """

    REQUIRED = ("name", "GAINS", "init", "__call__")

    GAINS: ClassVar[dict] = {}

    @required
    def init(self, e: jax.Array, de: jax.Array, gains: Any) -> Any:
        """Its memory at :math:`t = 0` (``()`` for a surface without memory)."""
        raise NotImplementedError

    @required
    def __call__(self, e: jax.Array, de: jax.Array, state: Any, gains: Any, ops: Any) -> tuple:
        r"""``(S, acc_corr, dstate)``: the sliding variable :math:`S`, the correction added to
        the nominal acceleration (:math:`a_{eq} = \text{nominal} + \text{acc\_corr}`, so that
        :math:`\dot S = 0` on the nominal model) and the time derivative of its memory."""
        raise NotImplementedError


class SwitchingLaw(Stage):
    r"""A switching law on one group of three channels, with its own gains ``GAINS``.

    Optional: ``ADAPTIVE`` (default False): its memory has an adaptive gain ``st.zeta1``
    ``(3, *batch)``, which the cascade logs and the metrics report (``zeta1_end``).
    """

    REQUIRED = ("name", "GAINS", "init", "output", "deriv")

    GAINS: ClassVar[dict] = {}
    ADAPTIVE: ClassVar[bool] = False

    @required
    def init(self, gains: Any) -> Any:
        """Its memory (a pytree of ``(3, *batch)`` arrays)."""
        raise NotImplementedError

    @required
    def output(self, S: jax.Array, st: Any, gains: Any, ops: Any) -> jax.Array:
        r""":math:`u_{sw}` ``(3, *batch)``, an acceleration (m/s², rad/s²)."""
        raise NotImplementedError

    @required
    def deriv(self, S: jax.Array, st: Any, gains: Any, ops: Any) -> Any:
        """The time derivative of its memory (the pytree of :meth:`init`)."""
        raise NotImplementedError

    def windup(self, dst: Any, saturated: jax.Array, excess: jax.Array, backcalc: float | None) -> Any:
        r"""Its memory derivative while the actuator saturates (``saturated (3, *batch)``, the
        realised minus commanded acceleration ``excess``): an adaptive law stops growing
        :math:`\zeta_1`; ``backcalc`` (a time constant, s, or None) feeds ``excess`` back to an
        integral term. By default the derivative unchanged."""
        return dst


# --- disturbance and adjoint --------------------------------------------------------------------


class Disturbance:
    r"""An external disturbance :math:`d(t)` ``(6, *batch)`` (m/s², rad/s²): a pytree (its
    arrays are leaves) with memory carried through the rollout. Required: :meth:`__call__`;
    :meth:`init` and :meth:`advance` default to no memory."""

    def init(self, dtype, batch: tuple[int, ...]) -> Any:
        return ()

    def __call__(self, t: jax.Array, state: Any = ()) -> jax.Array:
        """The disturbance at time ``t`` (evaluated at the integrator's stages)."""
        raise NotImplementedError

    def advance(self, state: Any, k: jax.Array, dt: float) -> Any:
        """Its memory after sample ``k``."""
        return ()


class DisturbanceKind(Stage):
    """A kind of ``[disturbance]`` section (``kind = "..."``): its schema ``fields`` /
    ``field_defaults`` and :meth:`build`, which makes the :class:`Disturbance` of a validated
    section. The kinds are registered objects like the other stages; the disturbances they build
    are data (pytrees), changed per scenario by the scenario families."""

    REQUIRED = ("name", "build")

    fields: ClassVar[dict[str, Field]] = {}
    field_defaults: ClassVar[dict[str, Any]] = {}

    @required
    def build(self, section: dict, arr: Any) -> Disturbance:
        """The disturbance of a validated section (``kind`` removed); ``arr`` makes an array of the
        simulation dtype."""
        raise NotImplementedError


class Adjoint:
    """How a rollout is differentiated; it runs the rollout's loop and changes no value."""

    def plant_rhs(self, plant: Plant):
        """The plant right-hand side this adjoint differentiates."""
        return plant.rhs

    def actuator(self, act: Actuator) -> Actuator:
        """The actuator this adjoint differentiates."""
        return act

    def scan(self, step, carry, n: int, *, store: bool, decimate: int):
        """The loop ``step(carry, k) -> (carry, log)`` over ``k = 0 .. n-1``; returns the final
        carry and the stacked logs of every ``decimate``-th sample (None unless ``store``)."""
        raise NotImplementedError
