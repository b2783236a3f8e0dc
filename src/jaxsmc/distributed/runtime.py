"""Running on JAX's multi-process runtime: :func:`start` (the pre-flight check, then
``jax.distributed.initialize``), :func:`is_writer` (process 0 writes the outputs), :func:`share`
(a value computed on process 0, given to every process) and :func:`leave` (stop at once when the
run cannot go on).

After :func:`start`, ``jax.devices()`` lists every process's devices and a mesh over them is one
global mesh; every process runs the same program on its own devices and the collectives
(``psum``, the all-gather of replicated outputs) go through the CPU collectives (gloo, JAX's
default on CPU) or the accelerators' own.
"""

from __future__ import annotations

import os
import pickle
import sys
from collections.abc import Callable
from typing import Any, NoReturn

import jax
import numpy as np

from ..sim.config import ConfigError
from . import link
from .cluster import Cluster
from .rendezvous import DistributedError, rendezvous


def start(c: Cluster, on_lost: Callable[[str], None] | None = None) -> None:
    """Join the run ``c``: :func:`~jaxsmc.distributed.rendezvous.rendezvous` (when the
    coordinator's address is known), then ``jax.distributed.initialize`` with ``c.timeout`` as
    the initialization and the heartbeat timeout (a process silent that long counts as dead).
    On every process but 0, when process 0 is gone or has left on an error
    (:mod:`~jaxsmc.distributed.link`), ``on_lost(why)`` is called on the link's thread; by default
    it leaves with :func:`describe_lost`'s line and exit code 1. Must run before JAX starts its
    backends."""
    conn = rendezvous(c) if c.coordinator is not None else None
    jax.distributed.initialize(
        coordinator_address=c.coordinator,
        num_processes=c.num_processes,
        process_id=c.process_id,
        initialization_timeout=c.timeout,
        heartbeat_timeout_seconds=c.timeout,
    )
    if (jax.process_count(), jax.process_index()) != (c.num_processes, c.process_id):
        raise ConfigError(
            f"this process was started as {c.process_id} of {c.num_processes} ({c.source}), the "
            f"coordinator counts it as {jax.process_index()} of {jax.process_count()}"
        )
    if conn is not None:
        link.watch(conn, on_lost or (lambda why: leave(f"jaxsmc: error: {describe_lost(why)}", 1)))


def is_writer() -> bool:
    """Whether this process writes the outputs: process 0 (always true in a single process)."""
    return jax.process_index() == 0


def _broadcast_bytes(data: bytes | None) -> bytes:
    """Process 0's ``data`` on every process (two broadcasts: the length, then the bytes)."""
    from jax.experimental import multihost_utils as mh

    mine = data if is_writer() and data is not None else b""
    n = int(mh.broadcast_one_to_all(np.asarray(len(mine) if is_writer() else 0, np.int64)))
    buf = np.frombuffer(mine, np.uint8) if is_writer() else np.zeros(n, np.uint8)
    return mh.broadcast_one_to_all(buf).tobytes()


def share(fn: Callable[[], Any]) -> Any:
    """``fn()`` run on process 0 only (it may read and write the outputs), its result (picklable)
    returned on every process. A :class:`ConfigError` it raises is raised on every process; any
    other error is re-raised on process 0 and a :class:`DistributedError` naming it elsewhere. In
    a single process, just ``fn()``."""
    if jax.process_count() == 1:
        return fn()
    err: Exception | None = None
    if is_writer():
        try:
            payload = ("ok", fn())
        except ConfigError as e:
            err, payload = e, ("config", str(e))
        except Exception as e:
            err, payload = e, ("failed", f"{type(e).__name__}: {e}")
    got = pickle.loads(_broadcast_bytes(pickle.dumps(payload) if is_writer() else None))
    if err is not None:
        raise err
    kind, value = got
    if kind == "config":
        raise ConfigError(value)
    if kind == "failed":
        raise DistributedError(f"process 0 failed: {value}")
    return value


def leave(message: str, code: int) -> NoReturn:
    """Write ``message`` on stderr and end this process now with ``code``. JAX's normal exit
    waits at a shutdown barrier for every process and, when one is gone, aborts with a page of
    log; leaving at once skips it. Process 0 first tells the others and waits for them
    (:func:`jaxsmc.distributed.link.leaving`). Outputs are written atomically (:mod:`jaxsmc.io`),
    so nothing is left half-written."""
    sys.stderr.write(message + "\n")
    sys.stdout.flush()
    sys.stderr.flush()
    link.leaving()
    os._exit(code)


AGAIN = "run the same command again to continue"
"""How a run that stopped on a failed process continues, unless its command says otherwise."""


def describe_failure(err: BaseException, how: str = AGAIN) -> str:
    """One line for a runtime error of a multi-process run (a collective that failed because a
    process died or cannot be reached), ending with ``how`` the user continues."""
    first = next((ln.strip() for ln in str(err).splitlines() if ln.strip()), type(err).__name__)
    return describe_lost(f"another process is gone or failed ({first[:300]})", how)


def describe_lost(why: str, how: str = AGAIN) -> str:
    """One line for a multi-process run that stopped because ``why``, ending with ``how`` the user
    continues."""
    return f"process {jax.process_index()} of {jax.process_count()}: the run stopped, {why}; {how}"


__all__ = [
    "DistributedError",
    "describe_failure",
    "describe_lost",
    "is_writer",
    "leave",
    "share",
    "start",
]
