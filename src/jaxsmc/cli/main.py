"""Command-line interface ``jaxsmc``: :func:`main` parses the arguments (:mod:`.parser`), sets JAX
up and runs the command (:mod:`.commands`).

Every command shares ``--preset``, ``--config``, ``--surface``, ``--x64``, ``--set``,
``--gains`` and ``--plugin``. Plug-ins (``--plugin FILE.py`` and the entry points of installed
packages, :mod:`jaxsmc.registry`) are loaded before the arguments are parsed, so a plug-in surface
is a valid ``--surface``. Bad input exits with code 2 and a one-line reason, before anything is
written.
"""

from __future__ import annotations

import os
import sys

from .. import registry
from ..distributed import DistributedError, describe_failure, leave, link, resolve, start, supervise
from ..distributed.runtime import AGAIN, describe_lost
from ..sim.config import ConfigError
from .commands import tune_config
from .parser import build_parser

__all__ = ["build_parser", "main", "tune_config"]


def _plugin_files(argv: list[str]) -> list[str]:
    """The ``--plugin`` values of ``argv`` (``--plugin F`` and ``--plugin=F``)."""
    files = []
    for i, a in enumerate(argv):
        if a == "--plugin" and i + 1 < len(argv):
            files.append(argv[i + 1])
        elif a.startswith("--plugin="):
            files.append(a.split("=", 1)[1])
    return files


def load_plugins(argv: list[str]) -> None:
    """Register the plug-ins of installed packages (entry points) and of ``--plugin`` files."""
    registry.load_entry_points()
    for f in _plugin_files(argv):
        registry.load_plugin_file(f)


def _cluster(args):
    """The :class:`~jaxsmc.distributed.Cluster` of ``--distributed`` and its options (None without
    it; its options without it are an error)."""
    opts = {
        "coordinator": getattr(args, "coordinator", None),
        "num_processes": getattr(args, "num_processes", None),
        "process_id": getattr(args, "process_id", None),
    }
    timeout = getattr(args, "dist_timeout", None)
    if not getattr(args, "distributed", False):
        if any(v is not None for v in (*opts.values(), timeout)):
            raise ConfigError(
                "--coordinator, --num-processes, --process-id and --dist-timeout need --distributed"
            )
        return None
    return resolve(**opts, **({} if timeout is None else {"timeout": timeout}))


CONTINUE = {
    "tune": "continue with jaxsmc tune --resume OUT",
    "attack": "continue with the same command and --resume",
}
"""How a distributed command that stopped on a failed process continues, where it is not the same
command again (:data:`jaxsmc.distributed.runtime.AGAIN`: an evaluation keeps its finished chunks; a
tuning and an attack keep their checkpoint and need ``--resume``)."""


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    command = next((a for a in argv if not a.startswith("-")), "")
    if "--distributed" in argv and command != "launch" and not supervise.supervised():
        return supervise.run(argv, f"jaxsmc {command}", CONTINUE.get(command, AGAIN))
    try:
        load_plugins(argv)
    except ConfigError as err:
        sys.stderr.write(f"jaxsmc: error: {err}\n")
        return 2
    parser = build_parser()
    args = parser.parse_args(argv)
    args.preset_given = getattr(args, "preset", None) is not None
    if getattr(args, "preset", "") is None:
        args.preset = "paper"
    prog = f"jaxsmc {args.command}"
    cluster = None
    try:
        import jax

        from ..batch.evaluate import configure_cpu_devices, enable_compilation_cache

        try:  # one CPU device per core; only possible before JAX starts its backends
            configure_cpu_devices()
        except RuntimeError:
            pass
        enable_compilation_cache()
        cluster = _cluster(args)
        if cluster is not None:
            how = CONTINUE.get(args.command, AGAIN)
            start(cluster, lambda why: leave(f"{prog}: error: {describe_lost(why, how)}", 1))
            if jax.process_index() != 0:  # process 0 prints the results; errors still go to stderr
                sys.stdout = open(os.devnull, "w")  # noqa: SIM115
        if getattr(args, "x64", False):
            jax.config.update("jax_enable_x64", True)
        args.func(args)
    except ConfigError as err:
        return _fail(cluster, f"{prog}: error: {err}", 2)
    except DistributedError as err:
        return _fail(cluster, f"{prog}: error: {err}", 1)
    except OSError as err:  # a file that cannot be written (the --out checks come first)
        where = f" {err.filename}" if err.filename else ""
        return _fail(cluster, f"{prog}: error:{where}: {err.strerror or err}", 2)
    except KeyboardInterrupt:
        return _fail(cluster, f"{prog}: interrupted", 130)
    except Exception as err:
        if cluster is None:
            raise
        if not isinstance(err, jax.errors.JaxRuntimeError):
            link.leaving()  # process 0: the others leave with a line before the traceback
            raise
        leave(f"{prog}: error: {describe_failure(err, CONTINUE.get(args.command, AGAIN))}", 1)
    return 0


def _fail(cluster, message: str, code: int) -> int:
    """Report a failed command: one line on stderr and ``code``; in a distributed run the process
    leaves at once (:func:`jaxsmc.distributed.leave`)."""
    if cluster is not None:
        leave(message, code)
    sys.stderr.write(message + "\n")
    return code


if __name__ == "__main__":
    raise SystemExit(main())
