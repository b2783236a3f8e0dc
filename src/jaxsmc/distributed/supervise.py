"""A distributed command runs under a small parent process, :func:`run`, so that whatever JAX's
runtime does when the run loses a process, the user sees one ``jaxsmc`` line and exit code 1.

The runtime's client ends a process whose coordinator is gone with ``abort`` and a page of C++
log, and neither can be switched off from Python. :mod:`~jaxsmc.distributed.link` usually ends the
process first, with its own line; the parent makes it certain. It runs the same command as a
child (``JAXSMC_SUPERVISED=1``, its own process group, killed with the parent), passes standard
output through, and passes standard error through line by line, keeping back the runtime's log
lines (absl's ``[IWEF]mmdd hh:mm:ss.uuuuuu thread file:line]`` and their continuations). At the
end:

- the child wrote a ``jaxsmc COMMAND: error:`` line: the kept-back lines are dropped, the exit code
  is the child's (1 if a signal ended it after that line);
- the child ended normally: the kept-back lines are written;
- the runtime aborted the child without a jaxsmc line: one line naming the runtime's status,
  exit code 1 (another signal: one line and 128 + the signal).

Signals the parent gets (Ctrl-C, ``SIGTERM`` from a scheduler) go to the child.
"""

from __future__ import annotations

import argparse
import os
import re
import signal
import subprocess
import sys

from ..sim.config import ConfigError
from .cluster import add_cluster_flags, resolve

CHILD = "JAXSMC_SUPERVISED"
"""Set in the child's environment: it runs the command itself."""

TTY = "JAXSMC_STDERR_TTY"
"""Set in the child's environment when the parent's standard error is a terminal."""

_RUNTIME = re.compile(
    rb"^(?:[IWEF]\d{4} \d\d:\d\d:\d\d\.\d+ +\d+ [^\]]+\]|Additional GRPC error information|:UNKNOWN:"
    rb"|terminate called|  what\(\):)"
)
_FATAL = re.compile(rb"^F\d{4} [^\]]+\] (?P<text>.*)$")
_JAXSMC = re.compile(rb"^jaxsmc \S+: (?:error|interrupted)")


def supervised() -> bool:
    """Whether this process is the child of :func:`run` (or should not be supervised)."""
    return os.environ.get(CHILD) == "1"


def _where(argv: list[str]) -> str:
    """``process I of N: `` of ``argv``'s cluster ('' where it does not resolve)."""
    p = argparse.ArgumentParser(add_help=False)
    add_cluster_flags(p)
    try:
        a, _ = p.parse_known_args(argv)
        c = resolve(a.coordinator, a.num_processes, a.process_id)
    except (ConfigError, SystemExit):
        return ""
    return f"process {c.process_id} of {c.num_processes}: "


def _die_with_parent() -> None:  # pragma: no cover - runs in the child before exec
    try:
        import ctypes

        ctypes.CDLL(None).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG (Linux)
    except (OSError, AttributeError):
        pass


def summary(rc: int, held: list[bytes]) -> tuple[str, int]:
    """What the parent says, and its exit code, for a child that ended with ``rc`` without a
    jaxsmc line, the runtime's lines ``held`` kept back."""
    fatal = [m for ln in held if (m := _FATAL.match(ln.rstrip(b"\n")))]
    if fatal:
        text = fatal[-1]["text"].decode(errors="replace")
        status = text.split("absl::Status: ", 1)[-1].split(". ", 2)
        return f"the distributed runtime ended this process ({'. '.join(status[:2])[:300]})", 1
    if rc < 0:
        return f"this process was ended by signal {-rc} ({signal.Signals(-rc).name})", 128 - rc
    return "", rc


def run(argv: list[str], prog: str, how: str, cmd: list[str] | None = None) -> int:
    """Run ``jaxsmc *argv`` (or ``cmd``) as a supervised child and return its exit code (see the
    module)."""
    env = {**os.environ, CHILD: "1", **({TTY: "1"} if sys.stderr.isatty() else {})}
    child = subprocess.Popen(
        cmd or [sys.executable, "-m", "jaxsmc.cli", *argv],
        env=env,
        stderr=subprocess.PIPE,
        process_group=0,
        preexec_fn=_die_with_parent if sys.platform.startswith("linux") else None,
    )
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, lambda s, _f: child.send_signal(s))
    out = sys.stderr.buffer
    held: list[bytes] = []
    said = False
    buf = b""
    assert child.stderr is not None  # started with stderr=PIPE
    fd = child.stderr.fileno()
    while chunk := os.read(fd, 65536):
        *lines, buf = (buf + chunk).split(b"\n")
        for ln in lines:
            ln += b"\n"
            if _RUNTIME.match(ln):
                held.append(ln)
                continue
            said = said or bool(_JAXSMC.match(ln))
            out.write(ln)
        if buf.startswith(b"\r"):  # a progress bar redrawn in place
            out.write(buf)
            buf = b""
        out.flush()
    rc = child.wait()
    if buf:
        held.append(buf) if _RUNTIME.match(buf) else out.write(buf)
    if said:
        return rc if rc > 0 else 1
    if rc == 0:
        out.writelines(held)
        return 0
    line, code = summary(rc, held)
    if not line:
        out.writelines(held)
    else:
        out.write(f"{prog}: error: {_where(argv)}the run stopped, {line}; {how}\n".encode())
    out.flush()
    return code


__all__ = ["CHILD", "TTY", "run", "summary", "supervised"]
