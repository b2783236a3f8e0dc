"""A plain TCP link from every process to process 0 (the coordinator), kept for the whole run, so
that losing process 0 is one line and exit code 1 on every survivor.

JAX's distributed runtime ends a process whose coordinator is gone with ``abort`` and a page of
C++ log (its client's missed-heartbeat callback, which ``jax.distributed.initialize`` does not let
a caller replace). A process killed by the kernel closes its sockets at once, so the other end of
the link reads end-of-file within microseconds, before the runtime's error path; its watcher
thread then ends the process with the caller's line.

Process 0 ends the link with one word: ``bye`` when it ends normally (the others stop watching and
JAX shuts down as usual), ``left`` when it leaves on an error of its own (the others leave too,
after a grace period in which an error they raise themselves, say the same bad input, is theirs to
report; process 0 waits for them before it ends, so the runtime never sees it vanish). End of file
without a word means process 0 is gone.
"""

from __future__ import annotations

import atexit
import socket
import threading
import time
from collections.abc import Callable

GRACE = 1.0
"""Seconds a process waits, after process 0 said ``left``, for its own error before it leaves."""

WAIT = 5.0
"""Seconds process 0, leaving, waits for the others to end."""

_peers: list[socket.socket] = []  # on process 0: one link per other process


def listen(port: int = 0) -> socket.socket:
    """Process 0: a listening socket on every address (IPv4 and IPv6 where the host has both), on
    ``port`` (0: a free port, for the others' links; the rendezvous listens on the coordinator's)."""
    if socket.has_dualstack_ipv6():
        return socket.create_server(("", port), family=socket.AF_INET6, dualstack_ipv6=True)
    return socket.create_server(("", port))


def accept(server: socket.socket, n: int, deadline: float) -> list[socket.socket]:
    """Process 0: the links of ``n`` processes that connect to ``server`` before ``deadline``
    (fewer if some do not)."""
    conns: list[socket.socket] = []
    while len(conns) < n and (left := deadline - time.monotonic()) > 0:
        server.settimeout(left)
        try:
            conn, _ = server.accept()
        except TimeoutError:
            break
        conn.settimeout(None)
        conns.append(conn)
    return conns


def hold(conns: list[socket.socket]) -> None:
    """Process 0: keep ``conns`` for the run; a normal end of the process says ``bye`` on each."""
    _peers.extend(conns)
    atexit.register(_say, b"bye")  # runs before JAX's own shutdown, registered at its import


def _say(word: bytes) -> None:
    for conn in _peers:
        try:
            conn.sendall(word)
        except OSError:  # that process is gone already
            pass


def leaving() -> None:
    """Process 0, leaving on an error: say ``left`` and wait (at most :data:`WAIT` seconds) for
    every other process to end. A no-op elsewhere and in a single process."""
    if not _peers:
        return
    _say(b"left")
    deadline = time.monotonic() + WAIT
    for conn in _peers:
        while (left := deadline - time.monotonic()) > 0:
            conn.settimeout(left)
            try:
                if not conn.recv(64):
                    break
            except OSError:
                break


def watch(conn: socket.socket, on_lost: Callable[[str], None]) -> threading.Thread:
    """Any other process: a daemon thread that reads ``conn`` and calls ``on_lost(why)`` (which
    should end the process) when process 0 is gone or has left; returns the thread."""

    def run():
        buf = b""
        while True:
            try:
                part = conn.recv(64)
            except OSError:
                part = b""
            if not part:
                on_lost("process 0 (the coordinator) is gone")
                return
            buf += part
            if b"bye" in buf:
                return
            if b"left" in buf:
                time.sleep(GRACE)
                on_lost("process 0 (the coordinator) stopped on an error; its message says why")
                return

    t = threading.Thread(target=run, name="jaxsmc-link", daemon=True)
    t.start()
    return t


__all__ = ["GRACE", "WAIT", "accept", "hold", "leaving", "listen", "watch"]
