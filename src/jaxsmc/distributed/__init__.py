"""Several processes, on one machine or many, as one JAX program: where a process stands
(:mod:`.cluster`), the pre-flight check of a start (:mod:`.rendezvous`), the link of every process
to process 0 (:mod:`.link`), the runtime (:mod:`.runtime`: start, the writer, values shared from
process 0), the parent that keeps the runtime's abort to one line (:mod:`.supervise`) and the local
launcher (:mod:`.launch`)."""

from .cluster import Cluster, check_address, resolve
from .rendezvous import DistributedError, rendezvous
from .runtime import describe_failure, is_writer, leave, share, start

__all__ = [
    "Cluster",
    "DistributedError",
    "check_address",
    "describe_failure",
    "is_writer",
    "leave",
    "rendezvous",
    "resolve",
    "share",
    "start",
]
