r"""The search for the worst scenarios of a disturbance set: projected gradient ascent from many
starts in one batch, random search and CMA-ES, each spending a budget of scenario-rollouts.

* **gradient** (:func:`gradient_attack`): ``starts`` points drawn by :func:`~jaxsmc.robust.sets.sample`,
  then per iteration one batched rollout with its reverse pass (exact forward, the surrogate
  derivatives of ``ste`` backward, :mod:`jaxsmc.control.surrogates`) and a signed step,
  :math:`p \leftarrow \Pi\big(p + \alpha_k\,(hi - lo)\,\mathrm{sign}\,\nabla_p c\big)` with
  :math:`\Pi` = :func:`~jaxsmc.robust.sets.project` and :math:`\alpha_k` a cosine schedule from
  ``lr`` to ``lr/10``. Every point evaluated counts as one rollout (its reverse pass costs about
  three more forward passes; the table reports the seconds too).
* **random** (:func:`random_attack`): batches of ``starts`` points of the same sampler.
* **cmaes** (:func:`cmaes_attack`): ``starts // popsize`` independent CMA-ES instances (the
  ``cma`` package) on the box coordinates scaled into :math:`[0, 1]` (``bounds`` [0, 1]), each
  started at a sampled point with step size :math:`\sigma_0`; every generation's candidates are
  projected and rolled out in one batch.

All three keep the ``keep`` worst points found (:class:`Worst`) and a history of the worst cost
against the rollouts spent and the seconds, compilation excluded (each method's programs are
compiled ahead of its clock; :attr:`Context.compile_seconds` holds how long that took).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from .._schema import ConfigError
from ..batch import evaluate as E
from ..control import surrogates
from ..sim.adjoint import checkpointed
from ..sim.built import Config
from ..sim.rollout import rollout, vary_like
from . import costs as C
from . import sets as Z

METHODS = ("gradient", "random", "cmaes")


def _spec(a):
    return P(*([None] * (np.ndim(a) - 1)), E.AXIS)


def _compile(local, example: Z.Point, devices, out_specs) -> E.OnMesh:
    """``local(cfg, points, scale)`` over a mesh of ``devices`` (the points split, the rest
    replicated); over several processes the outputs are gathered so that every process has them."""
    mesh = Mesh(np.array(devices), (E.AXIS,))
    fn = jax.shard_map(
        local, mesh=mesh, in_specs=(P(), jax.tree.map(_spec, example), P()), out_specs=out_specs
    )
    rep = NamedSharding(mesh, P())
    ins = (rep, jax.tree.map(lambda a: NamedSharding(mesh, _spec(a)), example), rep)
    outs = rep if E._spans_processes(devices) else None
    return E.OnMesh(jax.jit(fn, in_shardings=ins, out_shardings=outs), ins, devices)


def make_cost_fn(cfg: Config, dset: Z.DisturbanceSet, cost: Callable, example: Z.Point, devices, tile=E.TILE):
    """Compiled ``(cfg, points, scale) -> cost (B,)``: exact forward rollouts of the points,
    sharded over ``devices`` in tiles of ``tile``."""

    def local(c, p, scale):
        c = vary_like(c, p)
        return E._tiled(lambda q: cost(rollout(Z.apply(dset, c, q), store=False).metrics, scale), p, tile)

    return _compile(local, example, devices, P(E.AXIS))


def make_cost_and_grad(
    cfg: Config,
    dset: Z.DisturbanceSet,
    cost: Callable,
    example: Z.Point,
    devices,
    tile=E.TILE,
    checkpoint: int | None = 0,
):
    """Compiled ``(cfg, points, scale) -> (cost (B,), {coordinate: d cost / d coordinate})``:
    each scenario's gradient in its own coordinates (the gradient of the batch sum), reverse mode
    through the checkpointed rollout; ``cfg.ops`` chooses the derivative rules."""

    def per_tile(c, q, scale):
        def f(fl):
            m = rollout(
                Z.apply(dset, c, q.with_floats(fl)), store=False, adjoint=checkpointed(checkpoint)
            ).metrics
            v = cost(m, scale)
            return jnp.sum(v), v

        (_, v), g = jax.value_and_grad(f, has_aux=True)(q.floats())
        return v, g

    def local(c, p, scale):
        c = vary_like(c, p)
        return E._tiled(lambda q: per_tile(c, q, scale), p, tile)

    grads = {k: _spec(getattr(example, k)) for k in Z.FLOATS}
    return _compile(local, example, devices, (P(E.AXIS), grads))


@dataclasses.dataclass(frozen=True)
class Worst:
    """The ``keep`` highest costs seen and their points (numpy, trailing axis ``keep``)."""

    keep: int
    values: np.ndarray | None = None
    points: Z.Point | None = None

    def update(self, values, points: Z.Point) -> Worst:
        """A new :class:`Worst` with ``values`` of ``points`` folded in (non-finite costs rank
        last; ties keep the earlier point)."""
        v = np.asarray(values, np.float64)
        v = np.where(np.isfinite(v), v, -np.inf)
        p = jax.tree.map(np.asarray, points)
        if self.values is not None:
            v = np.concatenate([self.values, v])
            p = jax.tree.map(lambda a, b: np.concatenate([a, b], axis=-1), self.points, p)
        order = np.argsort(-v, kind="stable")[: self.keep]
        return Worst(self.keep, v[order], jax.tree.map(lambda a: a[..., order], p))

    @property
    def best(self) -> float:
        return -math.inf if self.values is None else float(self.values[0])


class AttackInterrupted(KeyboardInterrupt):
    """An attack stopped by an interrupt: ``worst`` holds what it found, ``state`` where it was."""

    def __init__(self, method: str, worst: Worst, state: dict, history: list):
        super().__init__(f"{method} attack interrupted after {state.get('rollouts', 0)} rollouts")
        self.method, self.worst, self.state, self.history = method, worst, state, history


@dataclasses.dataclass
class Context:
    """One attack's compiled pieces: the config (its gains), the set, the cost (a name of
    :mod:`jaxsmc.robust.costs` or a function ``(metrics, scale) -> (B,)``), its scale, the devices
    and the batch size ``starts`` (a multiple of the device count)."""

    cfg: Config
    dset: Z.DisturbanceSet
    cost: str | Callable
    scale: dict
    devices: list
    starts: int
    tile: int = E.TILE

    def __post_init__(self):
        if self.starts < len(self.devices) or self.starts % len(self.devices):
            raise ConfigError(
                f"--starts {self.starts}: must be a positive multiple of the {len(self.devices)} device(s)"
            )
        self._fns = {}
        self.compile_seconds = {}

    def _call(self, key: tuple, cfg: Config, p: Z.Point):
        """The compiled function ``key`` (:meth:`ready` compiles it on first use) applied to
        ``cfg``, the points and the scale."""
        self.ready(*key)
        fn, compiled = self._fns[key]
        out = compiled(*fn.place(cfg, _host(p), self._scale()))
        return jax.tree.map(np.asarray, out) if fn.multi else out

    def ready(self, kind: str, n: int) -> None:
        """Compile the ``kind`` ("fwd" or "grad") function for batches of ``n`` now, so that an
        attack's seconds count the search, not the compilation."""
        key = (kind, n)
        if key not in self._fns:
            cfg = self._grad_cfg() if kind == "grad" else self.cfg
            build = make_cost_and_grad if kind == "grad" else make_cost_fn
            fn = build(cfg, self.dset, self.cost_fn(), self.example(n), self.devices, self.tile)
            args = fn.place(cfg, _host(self.example(n)), self._scale())
            t = time.perf_counter()
            self._fns[key] = (fn, fn.jitted.lower(*args).compile())
            self.compile_seconds[kind] = time.perf_counter() - t

    def _grad_cfg(self) -> Config:
        return dataclasses.replace(self.cfg, ops=surrogates.make("ste"))

    def cost_fn(self) -> Callable:
        return C.get(self.cost) if isinstance(self.cost, str) else self.cost

    def example(self, n: int) -> Z.Point:
        return Z.sample(self.dset, jax.random.key(0), n, self.cfg.x0.dtype)

    def _scale(self):
        dt = self.cfg.x0.dtype
        return {"tv0": jnp.asarray(self.scale["tv0"], dt), "T": jnp.asarray(self.scale["T"], dt)}

    def forward(self, p: Z.Point) -> np.ndarray:
        """Exact cost of each point (numpy ``(B,)``)."""
        return np.asarray(self._call(("fwd", p.n), self.cfg, p))

    def grad(self, p: Z.Point):
        """Cost of each point and its gradient (exact forward, ``ste`` backward)."""
        return self._call(("grad", p.n), self._grad_cfg(), p)


def _host(p: Z.Point) -> Z.Point:
    """The points as numpy arrays: the compiled functions place them on the mesh themselves
    (an output of another compiled function carries a sharding of its own)."""
    return jax.tree.map(np.asarray, p)


def check_budget(budget: int, starts: int) -> None:
    if budget < starts:
        raise ConfigError(f"--budget {budget}: smaller than one population (--starts {starts} rollouts)")


def _row(method, rollouts, t0, worst: Worst, t_before=0.0):
    return {
        "method": method,
        "rollouts": rollouts,
        "seconds": t_before + time.perf_counter() - t0,
        "worst": worst.best,
    }


def _step_fn(dset: Z.DisturbanceSet):
    lo, hi = dset.box()

    @jax.jit
    def step(p: Z.Point, g: dict, alpha):
        f = {}
        for k, v in p.floats().items():
            w = jnp.asarray(hi[k] - lo[k], v.dtype)[..., None]
            gk = jnp.where(jnp.isfinite(g[k]), g[k], 0.0)
            f[k] = v + alpha * w * jnp.sign(gk)
        return Z.project(dset, p.with_floats(f))

    return step


def gradient_attack(
    ctx: Context,
    budget: int,
    *,
    seed: int = 0,
    lr: float = 0.1,
    keep: int = 5,
    resume: dict | None = None,
    progress: Callable | None = None,
) -> tuple[Worst, list]:
    """Projected signed-gradient ascent from ``ctx.starts`` starts for ``budget // starts``
    iterations; returns the worst points and the history (one row per iteration). ``resume``: the
    ``state`` of an :class:`AttackInterrupted` of the same call."""
    check_budget(budget, ctx.starts)
    iters = budget // ctx.starts
    step = _step_fn(ctx.dset)
    worst, hist, it0, t_before = Worst(keep), [], 0, 0.0
    p = Z.sample(ctx.dset, jax.random.fold_in(jax.random.key(seed), 1), ctx.starts, ctx.cfg.x0.dtype)
    if resume:
        worst, hist, it0, p = resume["worst"], resume["history"], resume["iter"], resume["points"]
        t_before = hist[-1]["seconds"] if hist else 0.0
    ctx.ready("grad", ctx.starts)
    t0 = time.perf_counter()
    done = it0
    try:
        for it in range(it0, iters):
            v, g = ctx.grad(p)
            new = worst.update(v, p)
            a = lr / 10 + 0.5 * (lr - lr / 10) * (1 + math.cos(math.pi * it / max(iters - 1, 1)))
            p_next = jax.tree.map(np.asarray, step(p, g, jnp.asarray(a, p.amp.dtype)))
            # the state changes at once, so that an interrupt leaves a consistent one
            worst, hist, p, done = (
                new,
                [*hist, _row("gradient", (it + 1) * ctx.starts, t0, new, t_before)],
                p_next,
                it + 1,
            )
            if progress is not None:
                progress(hist[-1], iters * ctx.starts)
    except KeyboardInterrupt:
        state = {"iter": done, "points": p, "worst": worst, "history": hist, "rollouts": done * ctx.starts}
        raise AttackInterrupted("gradient", worst, state, hist) from None
    return worst, hist


def random_attack(
    ctx: Context,
    budget: int,
    *,
    seed: int = 0,
    keep: int = 5,
    resume: dict | None = None,
    progress: Callable | None = None,
) -> tuple[Worst, list]:
    """Random search: ``budget // starts`` batches of ``starts`` sampled points."""
    check_budget(budget, ctx.starts)
    batches = budget // ctx.starts
    worst, hist, b0, t_before = Worst(keep), [], 0, 0.0
    if resume:
        worst, hist, b0 = resume["worst"], resume["history"], resume["iter"]
        t_before = hist[-1]["seconds"] if hist else 0.0
    ctx.ready("fwd", ctx.starts)
    t0 = time.perf_counter()
    done = b0
    try:
        for b in range(b0, batches):
            key = jax.random.fold_in(jax.random.fold_in(jax.random.key(seed), 2), b)
            p = Z.sample(ctx.dset, key, ctx.starts, ctx.cfg.x0.dtype)
            new = worst.update(ctx.forward(p), p)
            worst, hist, done = new, [*hist, _row("random", (b + 1) * ctx.starts, t0, new, t_before)], b + 1
            if progress is not None:
                progress(hist[-1], batches * ctx.starts)
    except KeyboardInterrupt:
        state = {"iter": done, "worst": worst, "history": hist, "rollouts": done * ctx.starts}
        raise AttackInterrupted("random", worst, state, hist) from None
    return worst, hist


def default_popsize(dim: int) -> int:
    """CMA-ES's default population :math:`4 + \\lfloor 3 \\ln n \\rfloor` for ``dim`` = n."""
    return 4 + int(3 * math.log(dim))


def cmaes_attack(
    ctx: Context,
    budget: int,
    *,
    seed: int = 0,
    sigma0: float = 0.2,
    popsize: int = 0,
    keep: int = 5,
    resume: dict | None = None,
    progress: Callable | None = None,
) -> tuple[Worst, list]:
    """``ctx.starts // popsize`` CMA-ES instances (``popsize`` 0: the default for the set's
    dimension) in the unit box, one batch per generation, for ``budget`` rollouts. A resumed run
    starts fresh instances at the worst points found so far (CMA's state is not kept)."""
    import cma  # the ecosystem's CMA-ES (pure numpy)

    check_budget(budget, ctx.starts)
    dset = ctx.dset
    dim = dset.dim()
    lam = popsize or default_popsize(dim)
    if lam > ctx.starts:
        raise ConfigError(f"--popsize {lam}: larger than --starts {ctx.starts}")
    n_inst = ctx.starts // lam
    gens = budget // (lam * n_inst)
    batch = lam * n_inst
    pad = math.ceil(batch / len(ctx.devices)) * len(ctx.devices)
    worst, hist, g0, t_before = Worst(keep), [], 0, 0.0
    start = Z.sample(dset, jax.random.fold_in(jax.random.key(seed), 3), n_inst, ctx.cfg.x0.dtype)
    if resume:
        worst, hist, g0 = resume["worst"], resume["history"], resume["iter"]
        t_before = hist[-1]["seconds"] if hist else 0.0
        idx = np.arange(n_inst) % worst.points.n
        start = Z.take(worst.points, idx)
    x0 = np.clip(Z.to_unit(dset, start), 1e-6, 1 - 1e-6)
    es = [
        cma.CMAEvolutionStrategy(
            x0[:, i], sigma0, {"bounds": [0, 1], "popsize": lam, "seed": seed * 1000 + i + 1, "verbose": -9}
        )
        for i in range(n_inst)
    ]
    seeds = np.asarray(Z.sample(dset, jax.random.fold_in(jax.random.key(seed), 4), pad).seed)
    ctx.ready("fwd", pad)
    t0 = time.perf_counter()
    done = g0
    try:
        for g in range(g0, gens):
            X = [np.asarray(e.ask()) for e in es]  # each (lam, dim)
            U = np.concatenate(X, 0).T  # (dim, batch)
            if pad > batch:
                U = np.concatenate([U, np.repeat(U[:, :1], pad - batch, axis=1)], axis=1)
            p = Z.project(dset, Z.from_unit(dset, U, seeds, ctx.cfg.x0.dtype))
            v = ctx.forward(p)[:batch]
            new = worst.update(v, Z.take(p, slice(0, batch)))
            worst, hist, done = new, [*hist, _row("cmaes", (g + 1) * batch, t0, new, t_before)], g + 1
            for i, e in enumerate(es):
                e.tell(list(X[i]), list(-v[i * lam : (i + 1) * lam]))
            if progress is not None:
                progress(hist[-1], gens * batch)
    except KeyboardInterrupt:
        state = {"iter": done, "worst": worst, "history": hist, "rollouts": done * batch}
        raise AttackInterrupted("cmaes", worst, state, hist) from None
    return worst, hist


def run_method(ctx: Context, method: str, budget: int, **kw) -> tuple[Worst, list]:
    """One of :data:`METHODS` on ``ctx`` with ``budget`` rollouts (keywords: those of the method)."""
    if method not in METHODS:
        raise ConfigError(f"unknown method {method!r}; known: {', '.join(METHODS)}")
    fn = {"gradient": gradient_attack, "random": random_attack, "cmaes": cmaes_attack}[method]
    allowed = {"gradient": ("seed", "lr"), "random": ("seed",), "cmaes": ("seed", "sigma0", "popsize")}
    return fn(
        ctx, budget, **{k: v for k, v in kw.items() if k in (*allowed[method], "keep", "resume", "progress")}
    )
