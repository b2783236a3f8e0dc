"""A pre-flight check of a multi-process start, :func:`rendezvous`, before JAX's coordination
service is started on the same port.

JAX's distributed client ends the process (``abort``, a page of C++ log) when it cannot register:
a coordinator that is not running, a process id the coordinator does not expect, processes that
never come. This check makes those one-line errors instead. Process 0 listens on the
coordinator's port; every other process connects (retrying until the timeout) and says its process
count and id; process 0 answers each with "ok" once all ``n - 1`` have come with the same count and
distinct ids, or with the error, and closes the port so that JAX's service can bind it. A count
that differs from the coordinator's, an id it does not expect or twice, is a
:class:`~jaxsmc.sim.config.ConfigError` (exit code 2) on every process that took part; a process
that does not come, or a coordinator that cannot be reached, within the timeout is a
:class:`DistributedError`.

The protocol is one JSON line each way: ``{"n": N, "id": I}`` and ``{"ok": true, "link": PORT}``
or ``{"error": "...", "bad_input": bool}``. On "ok" every other process opens its
:mod:`~jaxsmc.distributed.link` to process 0 on ``PORT`` (a free port of process 0's), which stays
open for the run.
"""

from __future__ import annotations

import json
import socket
import time

from ..sim.config import ConfigError
from . import link
from .cluster import Cluster


class DistributedError(RuntimeError):
    """A multi-process run that cannot start or go on: a process missing, dead or unreachable."""


def _send(conn: socket.socket, obj: dict) -> None:
    try:
        conn.sendall((json.dumps(obj) + "\n").encode())
    except OSError:  # that process is gone; it finds out on its own
        pass


def _recv(conn: socket.socket, deadline: float) -> dict | None:
    """One JSON line from ``conn`` before ``deadline`` (None if it closed or timed out)."""
    buf = b""
    while not buf.endswith(b"\n"):
        left = deadline - time.monotonic()
        if left <= 0:
            return None
        conn.settimeout(left)
        try:
            part = conn.recv(4096)
        except OSError:
            return None
        if not part:
            return None
        buf += part
    try:
        return json.loads(buf)
    except ValueError:
        return None


def _serve(c: Cluster, deadline: float) -> None:
    """Process 0: wait for the others' hellos and answer them."""
    port = c.host_port[1]
    try:
        server = link.listen(port)
    except OSError as err:
        raise DistributedError(f"process 0 cannot listen on port {port} ({err.strerror})") from None
    seen: dict[int, socket.socket] = {}
    error, bad_input = None, True
    try:
        while len(seen) < c.num_processes - 1 and error is None:
            left = deadline - time.monotonic()
            if left <= 0:
                missing = sorted(set(range(1, c.num_processes)) - set(seen))
                error, bad_input = (
                    f"process(es) {', '.join(map(str, missing))} of {c.num_processes} did not connect "
                    f"to the coordinator {c.coordinator} within {c.timeout} s",
                    False,
                )
                break
            server.settimeout(left)
            try:
                conn, _ = server.accept()
            except TimeoutError:
                continue
            hello = _recv(conn, min(deadline, time.monotonic() + 10.0))
            if not isinstance(hello, dict) or not {"n", "id"} <= hello.keys():
                conn.close()  # not one of ours (a port scan, a stray client)
                continue
            n, i = hello["n"], hello["id"]
            if n != c.num_processes:
                error = (
                    f"process {i} was started for {n} processes, the coordinator {c.coordinator} "
                    f"for {c.num_processes}"
                )
            elif not 1 <= i < n or i in seen:
                error = f"process id {i} is {'taken twice' if i in seen else 'not expected'} (0..{n - 1})"
            if error is None:
                seen[i] = conn
            else:
                _send(conn, {"error": error, "bad_input": True})
                conn.close()
        if error is not None:
            for conn in seen.values():
                _send(conn, {"error": error, "bad_input": bad_input})
        else:
            with link.listen() as server_link:
                for conn in seen.values():
                    _send(conn, {"ok": True, "link": server_link.getsockname()[1]})
                n = c.num_processes - 1
                links = link.accept(server_link, n, time.monotonic() + c.timeout)
            if len(links) < n:
                for conn in links:
                    conn.close()
                error, bad_input = (
                    f"{n - len(links)} process(es) did not open their link to the coordinator "
                    f"{c.coordinator} within {c.timeout} s",
                    False,
                )
            else:
                link.hold(links)
    finally:
        for conn in seen.values():
            conn.close()
        server.close()
    if error is not None:
        raise (ConfigError if bad_input else DistributedError)(error)


def _join(c: Cluster, deadline: float) -> socket.socket:
    """Any other process: say hello to process 0, wait for its answer and open the link."""
    host, port = c.host_port
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            raise DistributedError(
                f"the coordinator {c.coordinator} could not be reached within {c.timeout} s"
            )
        try:
            conn = socket.create_connection((host, port), timeout=min(left, 5.0))
        except OSError:
            time.sleep(min(0.2, max(left, 0)))
            continue
        with conn:
            _send(conn, {"n": c.num_processes, "id": c.process_id})
            reply = _recv(conn, deadline)
        if reply is None:  # closed before answering: e.g. JAX's service took the port already
            raise DistributedError(
                f"the coordinator {c.coordinator} did not answer within {c.timeout} s "
                "(is it an older jaxsmc, or was this process started late?)"
            )
        if "error" in reply:
            raise (ConfigError if reply.get("bad_input") else DistributedError)(reply["error"])
        try:
            left = max(deadline - time.monotonic(), 1.0)
            conn = socket.create_connection((host, reply["link"]), timeout=left)
        except (OSError, KeyError, TypeError):
            raise DistributedError(
                f"cannot open the link to the coordinator {c.coordinator} (is it an older jaxsmc?)"
            ) from None
        conn.settimeout(None)
        return conn


def rendezvous(c: Cluster) -> socket.socket | None:
    """Check that all ``c.num_processes`` processes are there with the same count and distinct ids,
    within ``c.timeout`` seconds; see the module docstring. Returns this process's link to process
    0 (None on process 0, which holds the others', and for one process)."""
    if c.num_processes == 1:
        return None
    deadline = time.monotonic() + c.timeout
    if c.process_id == 0:
        _serve(c, deadline)
        return None
    return _join(c, deadline)
