"""Where this process stands in a multi-process run, :class:`Cluster`, resolved by :func:`resolve`
from the command-line flags or the environment and validated before anything starts.

Each of the coordinator's address, the process count and this process's id comes from the first
source that gives it:

1. the flags (``--coordinator HOST:PORT``, ``--num-processes N``, ``--process-id I``);
2. JAX's own variables ``JAX_COORDINATOR_ADDRESS``, ``JAX_NUM_PROCESSES``, ``JAX_PROCESS_ID``
   (what ``jaxsmc launch`` sets);
3. SLURM's ``SLURM_NTASKS`` and ``SLURM_PROCID``;
4. Open MPI's ``OMPI_COMM_WORLD_SIZE`` and ``OMPI_COMM_WORLD_RANK``.

Under SLURM or Open MPI the address may be left out: JAX then derives it from the scheduler's
environment (the job's first node, a port from the job id), and the pre-flight check of
:mod:`jaxsmc.distributed.rendezvous` is skipped since its address is not known here.
"""

from __future__ import annotations

import dataclasses
import os
import re
from collections.abc import Mapping

from ..sim.config import ConfigError

DEFAULT_TIMEOUT = 300  # s: JAX's own initialization timeout


def add_cluster_flags(parser) -> None:
    """The flags of a run on several processes, added to ``parser`` (an ``argparse`` parser or
    argument group): ``--distributed``, the cluster's ``--coordinator``, ``--num-processes``,
    ``--process-id`` (:func:`resolve` reads them) and ``--dist-timeout``."""
    parser.add_argument(
        "--distributed",
        action="store_true",
        help="run as one of several processes forming one mesh; process 0 writes the outputs",
    )
    parser.add_argument(
        "--coordinator",
        metavar="HOST:PORT",
        default=None,
        help="process 0's address and a free port (default: JAX_COORDINATOR_ADDRESS; "
        "under SLURM or Open MPI, derived by JAX)",
    )
    parser.add_argument(
        "--num-processes",
        type=int,
        default=None,
        metavar="N",
        help="processes in the run (default: JAX_NUM_PROCESSES, SLURM_NTASKS or OMPI_COMM_WORLD_SIZE)",
    )
    parser.add_argument(
        "--process-id",
        type=int,
        default=None,
        metavar="I",
        help="this process, 0..N-1 (default: JAX_PROCESS_ID, SLURM_PROCID or OMPI_COMM_WORLD_RANK)",
    )
    parser.add_argument(
        "--dist-timeout",
        type=int,
        default=None,
        metavar="S",
        help="seconds to wait for every process to connect; a process silent this long counts as "
        "dead (default 300)",
    )


# (name of the source, its variable of the process count, of the process id)
_SOURCES = (
    ("JAX_* environment", "JAX_NUM_PROCESSES", "JAX_PROCESS_ID"),
    ("SLURM", "SLURM_NTASKS", "SLURM_PROCID"),
    ("Open MPI", "OMPI_COMM_WORLD_SIZE", "OMPI_COMM_WORLD_RANK"),
)
_ADDRESS = re.compile(r"^(?P<host>\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9][A-Za-z0-9._-]*):(?P<port>[0-9]+)$")


@dataclasses.dataclass(frozen=True)
class Cluster:
    """A validated place in a run of ``num_processes`` processes.

    Attributes:
        coordinator: ``HOST:PORT`` of process 0's coordination service; None when JAX derives it
            from a SLURM or Open MPI environment.
        num_processes: processes in the run, at least 1.
        process_id: this process's id, ``0 <= process_id < num_processes``; process 0 writes the
            outputs.
        timeout: seconds to wait for every process to connect, and after which a process that
            stopped answering counts as dead.
        source: where the count and id came from (for messages).
    """

    coordinator: str | None
    num_processes: int
    process_id: int
    timeout: int = DEFAULT_TIMEOUT
    source: str = "flags"

    @property
    def host_port(self) -> tuple[str, int]:
        """The coordinator's host (brackets of an IPv6 address removed) and port."""
        m = _ADDRESS.match(self.coordinator or "")
        if m is None:
            raise ConfigError("the coordinator's address is not known here")
        return m["host"].strip("[]"), int(m["port"])


def check_address(address: str, what: str = "--coordinator") -> str:
    """``address`` if it is ``HOST:PORT`` (host name, IPv4 or bracketed IPv6; port 1-65535), else
    :class:`ConfigError` naming ``what``."""
    m = _ADDRESS.match(address)
    if m is None or not 1 <= int(m["port"]) <= 65535:
        raise ConfigError(
            f"{what} {address!r}: expected HOST:PORT with a port in 1..65535 (e.g. node001:12345, "
            "127.0.0.1:12345, [::1]:12345)"
        )
    return address


def _int(text: str, what: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise ConfigError(f"{what} must be an integer, got {text!r}") from None


def resolve(
    coordinator: str | None = None,
    num_processes: int | None = None,
    process_id: int | None = None,
    timeout: int = DEFAULT_TIMEOUT,
    env: Mapping[str, str] = os.environ,
) -> Cluster:
    """The :class:`Cluster` of the flags given (None: not given), filled in from ``env`` in the
    order of the module docstring. Raises :class:`ConfigError` for a missing or malformed value,
    a process id outside ``0 .. num_processes - 1`` or a timeout below 1 s."""
    source = "flags"
    n, i = num_processes, process_id
    for name, n_var, i_var in _SOURCES:
        if n is not None and i is not None:
            break
        if n is None and n_var in env:
            n, source = _int(env[n_var], n_var), name
        if i is None and i_var in env:
            i, source = _int(env[i_var], i_var), name
    if n is None or i is None:
        missing = " and ".join(w for w, v in (("process count", n), ("process id", i)) if v is None)
        raise ConfigError(
            f"--distributed: the {missing} not given: pass --num-processes N --process-id I, set "
            "JAX_NUM_PROCESSES and JAX_PROCESS_ID, or run under SLURM or Open MPI"
        )
    if n < 1:
        raise ConfigError(f"the process count must be at least 1, got {n} ({source})")
    if not 0 <= i < n:
        raise ConfigError(f"process id {i} is out of range 0..{n - 1} for {n} processes ({source})")
    if coordinator is None and "JAX_COORDINATOR_ADDRESS" in env:
        coordinator = check_address(env["JAX_COORDINATOR_ADDRESS"], "JAX_COORDINATOR_ADDRESS")
    elif coordinator is not None:
        check_address(coordinator)
    if coordinator is None and source not in ("SLURM", "Open MPI"):
        raise ConfigError(
            "--distributed: the coordinator's address is not given: pass --coordinator HOST:PORT "
            "or set JAX_COORDINATOR_ADDRESS"
        )
    if timeout < 1:
        raise ConfigError(f"--dist-timeout must be at least 1 s, got {timeout}")
    return Cluster(coordinator, n, i, int(timeout), source)
