r"""Batch evaluation over scenarios: chunked, sharded over devices, metrics streamed in the carry.

:func:`make_evaluator` builds one compiled function per (config structure, chunk size, devices):
``shard_map`` over a 1-D mesh of devices splits the scenario (minor) axis, the base config is
replicated, the carry is cast to vary along the mesh axis before the scan (see
:mod:`jaxsmc.rollout`), and each device rolls its share out in one ``lax.scan`` keeping only the
streamed metrics, so memory is flat in the horizon. :func:`evaluate` runs the chunks, optionally
saving each finished chunk so an interrupted run can continue.

On a CPU host, call :func:`configure_cpu_devices` before JAX starts (the CLI does) so XLA sees one
CPU device per core: one CPU device computes on one core.

Several processes, on one machine or many: after :func:`jaxsmc.distributed.start` (``--distributed``)
``jax.devices()`` lists every process's devices and the mesh spans them all; every process runs
the same chunks, feeds the shards on its own devices and gets the gathered metrics
(:class:`OnMesh`; see ``docs/sharding.md``).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
import time
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from ..sim.adjoint import checkpointed
from ..sim.built import Config
from ..sim.config import ConfigError
from ..sim.metrics import Metrics
from ..sim.rollout import init_carry, rollout, vary_like
from . import families
from . import scenarios as S

AXIS = "scenarios"


def configure_cpu_devices(n: int | None = None) -> int:
    """Ask XLA for ``n`` CPU devices (default: ``JAX_NUM_CPU_DEVICES`` if set, which ``jaxsmc
    launch`` sets for each process it starts, else one per core). Must run before JAX initialises
    its backends; returns the number requested."""
    n = n or int(os.environ.get("JAX_NUM_CPU_DEVICES") or 0) or os.cpu_count() or 1
    jax.config.update("jax_num_cpu_devices", n)
    return n


def enable_compilation_cache(path: str | None = None) -> str:
    """Persist compiled executables across runs: in ``path``, else ``$JAXSMC_CACHE_DIR``, else
    ``~/.cache/jaxsmc/xla``."""
    default = os.path.join(os.path.expanduser("~"), ".cache", "jaxsmc", "xla")
    path = path or os.environ.get("JAXSMC_CACHE_DIR") or default
    os.makedirs(path, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", path)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return path


def select_devices(k: int | None):
    """The first ``k`` devices of every process (all if None); more than a process has is an
    error. In one process: the first ``k`` devices."""
    devs = jax.devices()
    if k is None:
        return devs
    local = jax.local_devices()
    if k < 1 or k > len(local):
        raise ConfigError(
            f"--devices {k}: this machine has {len(local)} {local[0].platform.upper()} device(s)"
        )
    by_process = [[d for d in devs if d.process_index == p] for p in range(jax.process_count())]
    return [d for ds in by_process for d in ds[:k]]


class OnMesh:
    """A compiled function over a mesh that may span several processes (``jax.distributed``).

    There, ``jax.jit`` takes only global arrays: :meth:`place` assembles each argument from this
    process's copy (every process holds all of it, sampled from the same seed) with its sharding,
    and the outputs, replicated, come back as numpy. In one process the arguments pass as they
    are and the outputs stay JAX arrays. ``lower`` lowers the placed arguments (for timing apart
    from compilation: call the compiled function with :meth:`place`'s arguments)."""

    def __init__(self, jitted: Callable, shardings: tuple, devices):
        self.jitted, self.shardings = jitted, shardings
        self.multi = _spans_processes(devices)

    def place(self, *args) -> tuple:
        if not self.multi:
            return args

        def put(sharding, a):
            if isinstance(a, jax.Array) and not a.is_fully_addressable:
                return a  # a global array already (placed before)
            x = np.asarray(a if isinstance(a, (np.ndarray, jax.Array)) else jnp.asarray(a))
            return jax.make_array_from_callback(x.shape, sharding, lambda idx: x[idx])

        def put_tree(sharding, tree):  # one sharding for a whole argument, or one per leaf
            return jax.tree.map(functools.partial(put, sharding), tree)

        return tuple(jax.tree.map(put_tree, s, a) for s, a in zip(self.shardings, args))

    def __call__(self, *args):
        out = self.jitted(*self.place(*args))
        return jax.tree.map(np.asarray, out) if self.multi else out

    def lower(self, *args):
        return self.jitted.lower(*self.place(*args))


def _spans_processes(devices) -> bool:
    return len({d.process_index for d in devices}) > 1


def _last_axis_spec(a):
    return P(*([None] * (np.ndim(a) - 1)), AXIS)


TILE = 512
"""Scenarios rolled out together on one device. Larger per-device batches run as consecutive tiles
of this size, each its own scan, so that a step's working set (about 200 rows of TILE numbers)
stays in the core's cache: on a 2-core CPU, float32, 4096 scenarios run at 1.0e7 scenario-steps/s
as one block of 2048 per device and at about 1.5e7 in tiles of 512 (``jaxsmc bench``)."""


GRAD_TILE = 256
"""The tile of :func:`make_value_and_grad`. Reverse mode keeps every step's intermediates of a
checkpoint segment, so its working set per tile is a segment's worth of them; at half the
evaluator's tile the gradient ran 1–6 % faster in four interleaved runs on paper-rotors, 4096 × 2 s
(docs/airframes.md), and the forward is fastest at 512."""


def _tile(n_local: int, tile: int) -> int:
    """The largest divisor of ``n_local`` not above ``tile``."""
    return max(d for d in range(1, min(tile, n_local) + 1) if n_local % d == 0)


def _split_tiles(sc: S.Scenarios, tile: int) -> S.Scenarios:
    """Scenarios with a leading tile axis: leaves ``(..., B)`` become ``(B // g, ..., g)``."""
    n, g = sc.n, _tile(sc.n, tile)
    return jax.tree.map(lambda a: jnp.moveaxis(a.reshape(a.shape[:-1] + (n // g, g)), -2, 0), sc)


def _tiled(fn, sc: S.Scenarios, tile: int):
    """``fn(scenarios) -> pytree with trailing batch axes``, run over consecutive tiles of ``sc``."""
    n = sc.n
    if _tile(n, tile) == n:
        return fn(sc)
    out = jax.lax.map(fn, _split_tiles(sc, tile))
    return jax.tree.map(lambda a: jnp.moveaxis(a, 0, -2).reshape(a.shape[1:-1] + (n,)), out)


def make_evaluator(cfg: Config, example: S.Scenarios, devices, tile: int = TILE) -> OnMesh:
    """Compiled ``(cfg, scenarios) -> Metrics`` for batches shaped like ``example`` (its size must
    be a multiple of ``len(devices)``), sharded over ``devices``, in tiles of ``tile`` per device.
    Over several processes the metrics are gathered (replicated) so that every process has them."""
    mesh = Mesh(np.array(devices), (AXIS,))

    def local(c, sc):
        c = vary_like(c, sc)
        return _tiled(lambda s: rollout(S.apply(c, s), store=False).metrics, sc, tile)

    out_specs = Metrics._make(
        P(None, AXIS) if f not in ("diverged", "t_div") else P(AXIS) for f in Metrics._fields
    )
    fn = jax.shard_map(
        local, mesh=mesh, in_specs=(P(), jax.tree.map(_last_axis_spec, example)), out_specs=out_specs
    )
    shard = NamedSharding(mesh, P())
    in_shardings = (shard, jax.tree.map(lambda a: NamedSharding(mesh, _last_axis_spec(a)), example))
    out_shardings = shard if _spans_processes(devices) else None
    return OnMesh(jax.jit(fn, in_shardings=in_shardings, out_shardings=out_shardings), in_shardings, devices)


def bytes_per_scenario(cfg: Config, example: S.Scenarios) -> int:
    """Estimated device memory one scenario needs in a metrics-only rollout: its carry, config and
    scenario leaves, times a margin of 8 for the step's temporaries."""
    one = S.take(example, slice(0, 1))
    carry = jax.eval_shape(lambda c, s: init_carry(S.apply(c, s)), cfg, one)
    cfg_b = jax.eval_shape(lambda c, s: S.apply(c, s), cfg, one)
    size = lambda t: sum(math.prod(a.shape) * a.dtype.itemsize for a in jax.tree.leaves(t))  # noqa: E731
    return 8 * (size(carry) + size(cfg_b) + size(one))


def chunk_size(n: int, ndev: int, per_scenario: int, budget: int, cap: int = 8192) -> int:
    """Scenarios per chunk: as many as ``budget`` bytes hold, at most ``cap`` and ``n`` rounded up,
    a multiple of the device count."""
    fits = budget // per_scenario
    if fits < ndev:
        raise ConfigError(
            f"memory budget of {budget} bytes is too small: one scenario needs about "
            f"{per_scenario} bytes on each of {ndev} device(s)"
        )
    c = min(fits, cap, math.ceil(n / ndev) * ndev)
    return max(ndev, (c // ndev) * ndev)


class Progress(NamedTuple):
    done: int
    total: int
    elapsed: float


def evaluate(
    cfg: Config,
    spec: families.Spec,
    *,
    n: int,
    seed: int = 0,
    split: str = "test",
    devices=None,
    chunk: int | None = None,
    memory_budget: int = 2 << 30,
    done: dict | None = None,
    on_chunk: Callable | None = None,
    progress: Callable | None = None,
) -> tuple[S.Scenarios, Metrics]:
    """Evaluate ``n`` scenarios of ``split`` drawn from ``spec`` with ``seed``.

    Args:
        devices: list of devices to shard over (default all).
        chunk: scenarios per chunk (default from ``memory_budget``).
        done: chunks already computed, ``{chunk_number: Metrics}`` (numpy), which are not re-run.
        on_chunk: called as ``on_chunk(i, metrics)`` after each newly finished chunk (numpy).
        progress: called with a :class:`Progress` after each chunk.

    Returns:
        All scenarios and their metrics (numpy, trailing axis ``n``), in scenario order.
    """
    if n < 1:
        raise ConfigError(f"--scenarios must be positive, got {n}")
    devices = devices or jax.devices()
    key = S.split_key(seed, split)
    if chunk is None:
        probe = S.sample(key, spec, 1)
        chunk = chunk_size(n, len(devices), bytes_per_scenario(cfg, probe), memory_budget)
    elif chunk < 1 or chunk % len(devices):
        raise ConfigError(f"chunk {chunk} must be a positive multiple of the {len(devices)} device(s)")
    n_chunks = math.ceil(n / chunk)
    # the last chunk is padded with the scenarios that follow (scenario i never depends on n)
    padded = S.sample(key, spec, n_chunks * chunk)
    scen = S.take(padded, slice(0, n))
    run = make_evaluator(cfg, S.take(padded, slice(0, chunk)), devices)
    done = dict(done or {})
    t0 = time.perf_counter()
    for i in range(n_chunks):
        if i not in done:
            sc = S.take(padded, slice(i * chunk, (i + 1) * chunk))
            met = jax.tree.map(np.asarray, run(cfg, sc))
            done[i] = met
            if on_chunk is not None:
                on_chunk(i, met)
        if progress is not None:
            progress(Progress(min((i + 1) * chunk, n), n, time.perf_counter() - t0))
    merged = jax.tree.map(
        lambda *chunks: np.concatenate(chunks, axis=-1)[..., :n], *(done[i] for i in range(n_chunks))
    )
    return scen, merged


def make_value_and_grad(
    cfg: Config,
    example: S.Scenarios,
    devices,
    cost: Callable,
    checkpoint: int | None = 0,
    tile: int = GRAD_TILE,
    has_aux: bool = False,
    n_args: int = 0,
    wrt: tuple[str, ...] = ("gains", "controller_leaves"),
    apply: Callable | None = None,
) -> OnMesh:
    """Compiled ``(cfg, scenarios, *args) -> (value, {field: d value / d cfg.field})`` where
    value is the mean over the batch of ``cost(metrics, *args)`` (per scenario, shape ``(B,)``),
    sharded like :func:`make_evaluator`: each device sums its scenarios, one ``psum`` adds the
    devices. Reverse mode through the checkpointed rollout (``checkpoint``: segment length, 0 =
    automatic, None = none).

    Only the config fields named in ``wrt`` are differentiated (default: the controller's gains
    and its own parameters, the command filter's ωn, everything a tuning can change); the rest
    (plant, reference, disturbance, ...) is held constant, so the backward pass computes no
    cotangent for it. The ``n_args`` extra arguments (e.g. cost weights) are traced and
    replicated, not differentiated:
    a new value does not recompile.

    ``apply(cfg, scenarios)`` builds the batched config (default
    :func:`jaxsmc.batch.scenarios.apply`; another scenario pytree, such as the points of
    :mod:`jaxsmc.robust.sets`, brings its own and needs an ``n`` property).

    With ``has_aux``, ``cost`` returns ``(total (B,), {name: (B,)})`` and the function returns
    ``((value, {name: batch mean}), gradient)``.
    """
    mesh = Mesh(np.array(devices), (AXIS,))
    n = example.n
    bad = [f for f in wrt if f not in Config.__dataclass_fields__]
    if bad:
        raise ValueError(f"wrt: not config fields: {', '.join(bad)}")

    def per_tile(c, s, args):
        out = cost(
            rollout((apply or S.apply)(c, s), store=False, adjoint=checkpointed(checkpoint)).metrics, *args
        )
        total, terms = out if has_aux else (out, {})
        return jnp.sum(total), {k: jnp.sum(v) for k, v in terms.items()}

    def local(d, c, sc, *args):
        # cast the replicated config to varying once, here: the gradient is then one psum, not an
        # all-reduce per use inside every step of the scan
        c = vary_like(dataclasses.replace(c, **d), sc)
        if _tile(sc.n, tile) == sc.n:
            total, terms = per_tile(c, sc, args)
        else:
            total, terms = jax.tree.map(
                jnp.sum, jax.lax.map(lambda s: per_tile(c, s, args), _split_tiles(sc, tile))
            )
        total, terms = jax.tree.map(lambda v: jax.lax.psum(v, AXIS) / n, (total, terms))
        return (total, terms) if has_aux else total

    out_specs = (P(), P()) if has_aux else P()
    fn = jax.shard_map(
        local,
        mesh=mesh,
        in_specs=(P(), P(), jax.tree.map(_last_axis_spec, example), *([P()] * n_args)),
        out_specs=out_specs,
    )

    def value_and_grad(c, sc, *args):
        d = {f: getattr(c, f) for f in wrt}
        return jax.value_and_grad(fn, has_aux=has_aux)(d, c, sc, *args)

    shard = NamedSharding(mesh, P())
    in_shardings = (
        shard,
        jax.tree.map(lambda a: NamedSharding(mesh, _last_axis_spec(a)), example),
        *([shard] * n_args),
    )
    return OnMesh(jax.jit(value_and_grad, in_shardings=in_shardings), in_shardings, devices)
