r"""Closed-loop rollout: one ``lax.scan`` over the samples of a sampled-data loop, driving the
stages of the config (reference → controller → actuator → plant with disturbance and sensing →
integrator → metrics; ``docs/architecture.md``).

At sample :math:`k`, :math:`t_k = k\,\Delta t` (SPEC, discrete-time semantics):

1. sensing: the controller sees :math:`y_{k-\delta}` = ``plant.observe``:math:`(x_{k-\delta})`,
   plus measurement noise if the config has any, with :math:`\delta` = ``sim.delay`` samples
   (before :math:`t = \delta\,\Delta t` it sees :math:`y_0`); a config with a per-scenario
   ``sensing_delay`` :math:`\tau_s` (s, a scenario family's draw) adds it, a fraction of a sample
   interpolated linearly between the two samples around :math:`t_k - \tau_s` (:func:`_delayed`);
2. the controller reads it, the reference and its memory and returns its command, its
   signals (errors, :math:`S_k`, ...) and its next memory, all from values at step :math:`k`;
3. over :math:`[t_k, t_k + \Delta t]` the command is held and the plant is sub-stepped
   ``sim.substeps`` times with :math:`h = \Delta t/\text{substeps}`: at each sub-step the
   actuator turns the command into the plant input (with memory of its own: motor lag; and
   the plant parameters it sets, ``feed``: :math:`\Omega_r`), and the plant advances by the
   configured integrator over :math:`h` with that input held and :math:`d` evaluated at the
   integrator's stages;
4. the metrics accumulate the true tracking errors and the plant input :math:`U_k` of the
   sample's first sub-step.

How the rollout is differentiated is the ``adjoint`` (:mod:`jaxsmc.sim.adjoint`).

Metrics are accumulated in the carry (:mod:`jaxsmc.sim.metrics`), so ``store=False`` rollouts keep no
per-step data. A sample whose next state or input is non-finite, or leaves the divergence bound,
ends the valid part of the rollout: the state and memory freeze there, ``diverged`` and ``t_div``
are reported, and later logged samples repeat the last valid values (``valid`` is false).

Batching: a config whose leaves carry one trailing batch axis (size B for what varies per scenario,
size 1 for what is shared; ``x0`` always ``(n, B)``) rolls out B scenarios in the same scan, with
the batch as the minor axis of every array (see :func:`jaxsmc.batch.stack`). ``jax.vmap`` of
:func:`rollout` over unbatched configs gives the same numbers.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from .. import registry
from .._xla.tactics import cotangent_once, keep, vary_like
from ..contracts import ControlOutput
from ..dynamics.plant import tracked_rows
from . import metrics as M
from .adjoint import Direct, segment_length
from .built import Config
from .integrators import INTEGRATORS

__all__ = [
    "Carry",
    "Result",
    "Trajectory",
    "init_carry",
    "make_step",
    "rollout",
    "segment_length",
    "simulate",
    "vary_like",
]


class Trajectory(NamedTuple):
    """Logged samples (every ``decimate``-th): ``t (n,)``, ``x (n, states)`` (in the plant's
    ``x0_names`` layout: the rigid body's in Euler angles and rates), ``U (n, inputs)``, the
    controller's logged ``signals`` (dict, each ``(n, channels)``; :attr:`e`, :attr:`S`,
    :attr:`zeta1` read them), the actuator's ``actuator`` info (dict), the controller memory
    ``ctrl`` (leaves with a leading ``n`` axis) and ``valid (n,)`` (false after a divergence)."""

    t: jax.Array
    x: jax.Array
    U: jax.Array
    signals: dict
    actuator: dict
    ctrl: Any
    valid: jax.Array

    @property
    def e(self):
        """Tracking errors ``(n, 6)`` (what the controller saw)."""
        return self.signals["e"]

    @property
    def S(self):
        """Sliding variables ``(n, 6)`` (None for a controller that has none)."""
        return self.signals.get("S")

    @property
    def zeta1(self):
        """Adaptive gains ``(n, 6)`` (None for a controller that has none)."""
        return self.signals.get("zeta1")


class Carry(NamedTuple):
    x: jax.Array
    ctrl: Any
    act: Any  # actuator memory, () for the ideal actuator
    dist: Any  # disturbance memory (gust filter state), () when stateless
    seen: Any  # the last delay_buffer() measurements (L, n, *batch), oldest first; () without delay
    acc: M.Accumulator
    diverged: jax.Array
    t_div: jax.Array
    last: tuple  # last valid (U, logged signals, actuator info), repeated in the log after a divergence


class Result(NamedTuple):
    """A rollout's outputs: ``traj`` (None when ``store=False``), ``metrics`` and the final carry."""

    traj: Any
    metrics: M.Metrics
    final: Carry


def _all_finite(tree, nb: int):
    """Per scenario: every element of every leaf finite. One sum per scenario: a NaN or inf anywhere
    makes it non-finite (reduces all but the ``nb`` trailing axes)."""
    sums = [jnp.sum(a, axis=tuple(range(a.ndim - nb))) for a in jax.tree.leaves(tree)]
    return jnp.isfinite(functools.reduce(jnp.add, sums))


def _expand(a, nb: int):
    """Trailing unit axes so an unbatched per-channel array broadcasts against a batched one."""
    return a.reshape(a.shape + (1,) * (nb - (a.ndim - 1))) if a.ndim - 1 < nb else a


def _measure(cfg: Config, x, k):
    """``(y, seen)``: the plant's output and what the controller sees of it (``y`` plus
    measurement noise if the config has any)."""
    y = cfg.model.observe(x)
    return y, (y if cfg.noise is None else cfg.noise(y, k))


UNROLL = 4
"""Plant sub-steps per sample up to which the sub-steps are unrolled (a ``fori_loop`` above)."""


def delay_buffer(cfg: Config) -> int:
    """Past measurements the loop keeps: ``sim.delay``, plus the samples that the largest
    per-scenario sensing delay (``sim.sensing_delay_max``, s) spans when the config has one."""
    extra = 0 if cfg.sensing_delay is None else math.ceil(cfg.sim.sensing_delay_max / cfg.sim.dt - 1e-9)
    return cfg.sim.delay + extra


def _delayed(cfg: Config, buf, seen):
    r"""``(what the controller sees, next buffer)``: the measurement ``sim.delay`` samples ago;
    with a per-scenario ``sensing_delay`` :math:`\tau_s`, the delay is
    :math:`\delta = \text{delay} + \tau_s/\Delta t` samples and the controller sees
    :math:`\sum_j \max(0, 1 - |j - \delta|)\, y_{k-j}`, the linear interpolation between the
    samples around :math:`t_k - \delta\,\Delta t` (exactly :math:`y_{k-\delta}` for a whole
    :math:`\delta`). ``buf`` holds the :func:`delay_buffer` last measurements, oldest first."""
    if not delay_buffer(cfg):
        return seen, buf
    if cfg.sensing_delay is None:
        return buf[0], jnp.concatenate([buf[1:], seen[None]])
    hist = jnp.concatenate([buf, seen[None]])  # hist[L - j] = y_{k-j}
    L = hist.shape[0] - 1
    delta = cfg.sim.delay + cfg.sensing_delay / cfg.sim.dt
    ago = jnp.arange(L, -1, -1, dtype=seen.dtype).reshape((L + 1,) + (1,) * (seen.ndim - 1))
    w = jnp.maximum(0.0, 1.0 - jnp.abs(ago - delta))  # (L + 1, *batch): hat weights per sample
    return jnp.sum(w[:, None] * hist, axis=0), hist[1:]


def _prepare(cfg: Config, out: ControlOutput):
    """What the actuator makes of a held command, once a sample: the controller's own preparation
    if it made one (``out.actuator_cmd``, one allocation for both), else the actuator's
    ``prepare``."""
    if out.actuator_cmd is not None:
        return out.actuator_cmd
    return cfg.actuator.prepare(out.u, cfg.actuator_params, cfg.ops)


def _upright(cfg: Config, x):
    """Per scenario: roll and pitch within ``termination.tilt_bound`` degrees (read from the state in the
    plant's ``x0_names`` layout)."""
    names = cfg.model.x0_names
    if "phi" not in names or "theta" not in names:
        raise registry.PluginError(
            f"termination.tilt_bound: plant {cfg.model.name!r} has no states phi, theta"
        )
    r = jnp.unstack(cfg.model.describe(x))
    bound = math.radians(cfg.sim.tilt_bound)
    return (jnp.abs(r[names.index("phi")]) <= bound) & (jnp.abs(r[names.index("theta")]) <= bound)


def _check_stages(cfg: Config, u, signals, U) -> None:
    """Trace-time checks of the stages' outputs against their interfaces (static shapes only)."""
    n_in = len(cfg.model.input_names)
    if "e" not in signals or signals["e"].shape[:1] != (6,):
        raise registry.PluginError(
            f"controller plug-in {cfg.controller.name!r}: its signals must "
            "hold 'e', the six tracking errors (6, *batch)"
        )
    missing = [k for k in cfg.controller.logged if k not in signals]
    if missing:
        raise registry.PluginError(
            f"controller plug-in {cfg.controller.name!r}: logged signals "
            f"{missing} are not among its signals {sorted(signals)}"
        )
    for who, name, a in (("controller", cfg.controller.name, u), ("actuator", cfg.actuator.name, U)):
        if a.shape[:1] != (n_in,):
            raise registry.PluginError(
                f"{who} plug-in {name!r}: returns {a.shape[0]} inputs, the "
                f"plant {cfg.model.name!r} takes {n_in} {cfg.model.input_names}"
            )


def _checked_rhs(cfg: Config, rhs):
    """The plant's right-hand side, with a trace-time check that it returns the state's shape."""

    def f(x, u, d, p):
        dx = rhs(x, u, d, p)
        if dx.shape != x.shape:
            raise registry.PluginError(
                f"plant plug-in {cfg.model.name!r}: rhs returns shape "
                f"{dx.shape} for a state of shape {x.shape}"
            )
        return dx

    return f


def _logged(cfg: Config, signals: dict) -> dict:
    return {name: signals[name] for name in cfg.controller.logged}


def make_step(cfg: Config, store: bool = True, adjoint=None):
    r"""The scan body ``(carry, k) -> (carry, log)`` of ``cfg`` (a pure function of its arguments);
    with ``store=False`` it keeps no log and no last-valid values, and returns ``log=None``.

    One sample :math:`k` (:math:`t_k = k\,\Delta t`): sense (the plant's output, noise, the
    delay), control (:meth:`~jaxsmc.contracts.Controller.step`), actuate and integrate over the
    plant's sub-steps with the command held, check for a divergence, then account (metrics, log,
    next carry)."""
    adjoint = Direct() if adjoint is None else adjoint
    act = adjoint.actuator(cfg.actuator)
    if act != cfg.actuator:  # the controller's limits see the same actuator
        cfg = dataclasses.replace(cfg, actuator=act)
    dt = cfg.sim.dt
    ctrl, act, plant = cfg.controller, cfg.actuator, cfg.model
    integrate = INTEGRATORS[cfg.sim.integrator]
    plant_rhs = _checked_rhs(cfg, adjoint.plant_rhs(plant))
    cparams = ctrl.params(cfg)
    dtype = cfg.x0.dtype
    nb = cfg.x0.ndim - 1
    n_sub = cfg.sim.substeps
    h = dt / n_sub

    def sense(c: Carry, k):
        """``(y, seen, next buffer)``: the plant's output and what the controller sees of it."""
        y, now = _measure(cfg, c.x, k)
        seen, buf = _delayed(cfg, c.seen, now)
        return y, seen, buf

    def control(c: Carry, seen, t) -> ControlOutput:
        # The barrier changes no value; measured, the forward pass is faster with it
        # (docs/performance.md: XLA:CPU removes barriers before fusion, so it acts on the
        # simplification passes that come first).
        return jax.lax.optimization_barrier(ctrl.step(c.ctrl, seen, t, cfg.reference, cparams, dt, cfg.ops))

    def plant_step(x, a, cmd, t, dist):
        """One plant step of length ``h`` from ``t``: actuator, then integrator."""
        U, a, info = act.step(a, cmd, cfg.actuator_params, h, cfg.ops)
        # U is read by the integrator's stages, the metrics and the divergence check: its
        # cotangent is summed once (docs/performance.md).
        U = cotangent_once(U)
        pp = act.feed(cfg.plant, info)
        rhs = lambda s, xx: plant_rhs(xx, U, _expand(cfg.disturbance(s, dist), nb), pp)  # noqa: E731
        return plant.project(integrate(rhs, t, x, h)), a, U, info

    def actuate(c: Carry, cmd, t):
        """``(x, actuator memory, U, info)`` after the sample's ``n_sub`` plant steps, the command
        held; ``U`` and ``info`` of the first (what the sample logs)."""
        x, a, U, info = plant_step(c.x, c.act, cmd, t, c.dist)
        if 1 < n_sub <= UNROLL:  # a few sub-steps: unrolled (measured faster than a loop)
            for j in range(1, n_sub):
                x, a = plant_step(x, a, cmd, t + j * h, c.dist)[:2]
        elif n_sub > UNROLL:

            def sub(j, xa):
                return plant_step(*xa, cmd, t + j.astype(dtype) * h, c.dist)[:2]

            x, a = jax.lax.fori_loop(1, n_sub, sub, (x, a))
        return x, a, U, info

    def true_errors(sig: dict, seen, y) -> dict:
        """The signals with the true tracking errors: what noise and delay hid from the
        controller added back."""
        if cfg.noise is None and not delay_buffer(cfg):
            return sig
        return {**sig, "e": sig["e"] - (tracked_rows(plant, seen) - tracked_rows(plant, y))}

    def alive(x, U):
        """Per scenario: no divergence this sample. ``|x| <= bound`` is false for NaN too; checking
        U covers the controller memory: every derivative of that memory is built from quantities
        U_k depends on (errors, S, zeta1, the attitude command), so with x_k bounded a non-finite
        memory shows in U_k first."""
        ok = jnp.all(jnp.abs(x) <= cfg.divergence_bound, axis=0) & _all_finite(U, nb)
        if cfg.sim.tilt_bound:  # a tumble ends the rollout too
            ok = ok & _upright(cfg, x)
        return ok

    def step(c: Carry, k):
        t = k.astype(dtype) * dt
        y, seen, seen_buf = sense(c, k)
        out = control(c, seen, t)
        # what the actuator makes of the held command, once a sample (the rotors: allocation,
        # desaturation, speed commands); its sub-steps only integrate its memory
        x, act_state, U, act_info = actuate(c, _prepare(cfg, out), t)
        _check_stages(cfg, out.u, out.signals, U)
        sig = true_errors(out.signals, seen, y)
        ok = alive(x, U)
        valid = ~c.diverged & ok
        saturated = act_info.get("saturated")
        acc = M.update(c.acc, k.astype(dtype), t, sig["e"], U, valid, cfg.metrics, dt, saturated)
        hold = lambda new, old: keep(valid, new, old)  # noqa: E731
        last = hold((U, _logged(cfg, sig), act_info), c.last) if store else c.last
        log = (t, plant.describe(c.x), *last, c.ctrl, valid) if store else None
        nxt = Carry(
            x=hold(x, c.x),
            ctrl=hold(out.state, c.ctrl),
            act=hold(act_state, c.act),
            dist=cfg.disturbance.advance(c.dist, k, dt),
            seen=hold(seen_buf, c.seen),
            acc=acc,
            diverged=c.diverged | ~ok,
            t_div=jnp.where(c.diverged | ok, c.t_div, t),
            last=last,
        )
        return nxt, log

    return step


def init_carry(cfg: Config) -> Carry:
    """Carry at :math:`t = 0`: initial state, controller and actuator memory, empty accumulator.
    Every leaf has the batch shape ``cfg.x0.shape[1:]`` as trailing axes."""
    dtype = cfg.x0.dtype
    batch = cfg.x0.shape[1:]
    t0 = jnp.zeros((), dtype)
    ctrl, act = cfg.controller, cfg.actuator
    params = ctrl.params(cfg)
    x0 = cfg.model.initial_state(cfg.x0)  # sim.x0's layout to the plant's state
    _, seen = _measure(cfg, x0, jnp.int32(0))
    cs = ctrl.init(seen, t0, cfg.reference, params, cfg.ops)
    # U_prev of the accumulator starts at U_0 so the total variation has no spurious first jump.
    out = ctrl.step(cs, seen, t0, cfg.reference, params, cfg.sim.dt, cfg.ops)
    sig = out.signals
    act_state = act.init(out.u, cfg.actuator_params)
    h = cfg.sim.dt / cfg.sim.substeps
    U0, _, act_info = act.step(act_state, _prepare(cfg, out), cfg.actuator_params, h, cfg.ops)
    d = delay_buffer(cfg)
    carry = Carry(
        x=x0,
        ctrl=cs,
        act=act_state,
        dist=cfg.disturbance.init(dtype, batch),
        seen=jnp.broadcast_to(seen, (d,) + seen.shape) if d else (),
        acc=M.init(U0, dtype),
        diverged=jnp.zeros(batch, bool),
        t_div=jnp.full(batch, jnp.inf, dtype),
        last=(U0, _logged(cfg, sig), act_info),
    )
    full = lambda a: jnp.broadcast_to(a, a.shape[: a.ndim - len(batch)] + batch)  # noqa: E731
    return vary_like(jax.tree.map(full, carry), cfg)


def _finalize(cfg: Config, final: Carry) -> M.Metrics:
    zeta1 = cfg.controller.adaptive_gains(final.ctrl)
    return M.finalize(final.acc, final.diverged, final.t_div, cfg.sim.dt, zeta1)


def rollout(cfg: Config, *, store: bool = True, decimate: int = 1, adjoint=None) -> Result:
    """Simulate ``cfg`` over ``cfg.sim.n_steps`` samples: the step of :func:`make_step`, looped
    by the adjoint (:meth:`~jaxsmc.sim.adjoint.Direct.scan`).

    Args:
        cfg: the configuration (a pytree; its ``sim`` and stage objects are static).
        store: keep the logged trajectory; with ``False`` only the streamed metrics are returned.
        decimate: log every ``decimate``-th sample (must divide ``n_steps``).
        adjoint: how the rollout is differentiated (:mod:`jaxsmc.sim.adjoint`; default
            :class:`~jaxsmc.sim.adjoint.Direct`). :class:`~jaxsmc.sim.adjoint.Checkpointed`
            runs the scan over checkpointed segments (metrics-only rollouts): memory grows as
            √n instead of n, for one more forward pass.
    """
    n = cfg.sim.n_steps
    if decimate < 1 or n % decimate:
        raise ValueError(f"decimate={decimate} must be a positive divisor of n_steps={n}")
    adjoint = Direct() if adjoint is None else adjoint
    step = make_step(cfg, store, adjoint)
    final, logs = adjoint.scan(step, init_carry(cfg), n, store=store, decimate=decimate)
    traj = Trajectory(*logs) if store else None
    return Result(traj, _finalize(cfg, final), final)


simulate = jax.jit(rollout, static_argnames=("store", "decimate", "adjoint"))
"""``jax.jit`` of :func:`rollout`; recompiles only when the static parts of the config change."""
