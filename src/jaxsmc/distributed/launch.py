"""The local launcher behind ``jaxsmc launch -n N -- COMMAND ...``: :func:`launch` starts N
processes of ``jaxsmc COMMAND ... --distributed`` on this machine as one run, prefixes each line
they print with ``[i]``, and stops them all as soon as one fails.

Each process gets JAX's variables (``JAX_COORDINATOR_ADDRESS`` = 127.0.0.1 and a free port,
``JAX_NUM_PROCESSES``, ``JAX_PROCESS_ID``) and ``JAX_NUM_CPU_DEVICES`` (its XLA CPU devices, one
by default: N processes of one device each use N cores). Where the machine has at least N cores
for this process, process ``i`` is bound to its own share of them (:func:`core_shares`): unbound,
two processes of one device each ran the `jaxsmc bench` forward pass at 0.57x the throughput of
one process with two devices on a 2-core machine, bound at 0.95x (docs/sharding.md).
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Sequence

GRACE = 5.0  # s: how long a process that is told to stop has before it is killed


def free_port() -> int:
    """A TCP port of this machine that nobody listens on now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def child_env(i: int, n: int, port: int, cpu_devices: int, base=os.environ) -> dict:
    """The environment of process ``i`` of ``n``."""
    return {
        **base,
        "JAX_COORDINATOR_ADDRESS": f"127.0.0.1:{port}",
        "JAX_NUM_PROCESSES": str(n),
        "JAX_PROCESS_ID": str(i),
        "JAX_NUM_CPU_DEVICES": str(cpu_devices),
        "PYTHONUNBUFFERED": "1",
    }


def core_shares(n: int, cores: Sequence[int] | None = None) -> list[tuple[int, ...]] | None:
    """The cores of each of ``n`` processes: ``cores`` (default: those this process may run on)
    cut into ``n`` consecutive shares of equal size, the remainder left out; None when there are
    fewer cores than processes or the platform cannot bind processes to cores."""
    if cores is None:
        if not hasattr(os, "sched_getaffinity"):
            return None
        cores = sorted(os.sched_getaffinity(0))
    k = len(cores) // n
    if k < 1:
        return None
    return [tuple(cores[i * k : (i + 1) * k]) for i in range(n)]


def _bind(cores):
    """The ``preexec_fn`` of a child bound to ``cores`` (None: unbound)."""
    return None if cores is None else (lambda: os.sched_setaffinity(0, cores))


def _pump(i: int, stream, out, lock: threading.Lock) -> None:
    for line in iter(stream.readline, b""):
        with lock:
            out.write(f"[{i}] ".encode() + line)
            out.flush()


def launch(
    argv: Sequence[str],
    n: int,
    *,
    cpu_devices: int = 1,
    port: int | None = None,
    python: str = sys.executable,
    out=None,
    log=lambda line: sys.stderr.write(line + "\n"),
) -> int:
    """Run ``python -m jaxsmc.cli *argv --distributed`` as processes 0 .. n-1 and wait for them.
    Their output (stdout and stderr) goes to ``out`` (default: this process's stdout), each line
    prefixed with ``[i]``. Returns 0 when every process succeeded; otherwise the exit code of the
    first one that failed (1 for a signal), after the others are stopped (SIGTERM, then SIGKILL
    after :data:`GRACE` seconds) and ``log`` got a line saying which failed."""
    out = out or sys.stdout.buffer
    port = port or free_port()
    cmd = [python, "-m", "jaxsmc.cli", *argv]
    if "--distributed" not in argv:
        cmd.append("--distributed")
    lock = threading.Lock()
    procs, pumps = [], []
    cut = core_shares(n)
    shares: list[tuple[int, ...] | None] = [None] * n if cut is None else list(cut)
    for i in range(n):
        p = subprocess.Popen(
            cmd,
            env=child_env(i, n, port, cpu_devices),
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            preexec_fn=_bind(shares[i]),
        )
        procs.append(p)
        pumps.append(threading.Thread(target=_pump, args=(i, p.stdout, out, lock), daemon=True))
        pumps[-1].start()
    failed = None
    try:
        while failed is None and any(p.poll() is None for p in procs):
            failed = next((i for i, p in enumerate(procs) if p.poll() not in (None, 0)), None)
            time.sleep(0.05)
        if failed is None:
            failed = next((i for i, p in enumerate(procs) if p.returncode), None)
    except KeyboardInterrupt:
        for p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        _stop(procs)
        return 130
    if failed is not None:
        _stop(procs)
    for t in pumps:
        t.join(timeout=GRACE)
    if failed is None:
        return 0
    code = procs[failed].returncode
    others = [i for i in range(n) if i != failed]
    log(
        f"jaxsmc launch: process {failed} of {n} exited with "
        + (f"code {code}" if code > 0 else f"signal {-code}")
        + (f"; stopped process(es) {', '.join(map(str, others))}" if others else "")
    )
    return code if code > 0 else 1


def _stop(procs) -> None:
    """SIGTERM to the processes still running, SIGKILL to those still there after GRACE."""
    for p in procs:
        if p.poll() is None:
            p.terminate()
    deadline = time.monotonic() + GRACE
    for p in procs:
        try:
            p.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
