"""The ``jaxsmc`` argument parser: the commands, their options, defaults and help texts. Bad
arguments exit with code 2 and a one-line reason."""

from __future__ import annotations

import argparse
import sys

from .._version import __version__
from ..distributed.cluster import add_cluster_flags
from ..sim.config import SURFACES
from . import commands as C


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit code 2
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)


class _Fmt(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    pass


def _set_option(p, help: str) -> None:
    """``--set KEY=VALUE ...`` (repeatable, into ``args.overrides``)."""
    p.add_argument(
        "--set", dest="overrides", metavar="KEY=VALUE", action="extend", nargs="+", default=[], help=help
    )


def _common(full_config: bool = True) -> _Parser:
    p = _Parser(add_help=False)
    g = p.add_argument_group("configuration (shared by every command)")
    g.add_argument(
        "--preset", default="paper", help="packaged preset name, or a config file (which may extend one)"
    )
    if full_config:
        g.add_argument(
            "--config",
            metavar="FILE",
            default=None,
            help="a TOML config instead of a preset; extends = 'PRESET' or 'FILE' at its top takes "
            "everything it does not set from that base",
        )
    g.add_argument(
        "--surface",
        choices=sorted(SURFACES),
        default=None,
        help="sliding surface (default: the preset's controller.surface)",
    )
    g.add_argument("--x64", action="store_true", help="simulate in float64 (default float32)")
    _set_option(
        g,
        "override a config field by dotted name, e.g. sim.T=5 "
        "gains.lam1=[90,80,70,80,80,90] disturbance.amplitude=2 controller.wn=100",
    )
    g.add_argument(
        "--gains",
        metavar="FILE",
        default=None,
        help="TOML file with a [gains] table (e.g. a tuning run's gains.toml); one tuned for another "
        "controller is refused, one tuned on another airframe is a warning",
    )
    g.add_argument(
        "--strict",
        action="store_true",
        help="a gains file tuned on another airframe (its [meta] airframe_hash) is an error",
    )
    g.add_argument(
        "--plugin",
        metavar="FILE.py",
        action="append",
        default=[],
        help="a Python file that registers plug-in stages (surfaces, switching laws, "
        "controllers, plants, actuators); repeatable, loaded before anything else",
    )
    return p


def distributed_options() -> _Parser:
    """The options of a command that runs on several processes (``jax.distributed``): a parent
    parser for ``evaluate``, ``tune``, ``bench``, ``attack`` and any other command that evaluates
    on a mesh (``parents=[distributed_options()]``; the command then reads ``args.distributed``)."""
    p = _Parser(add_help=False)
    g = p.add_argument_group("several processes (docs/sharding.md; jaxsmc launch starts them on one machine)")
    add_cluster_flags(g)
    return p


def _int_list(text):
    try:
        vals = [int(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from None
    if not vals or min(vals) < 1:
        raise argparse.ArgumentTypeError(f"batch sizes must be positive, got {text!r}")
    return vals


def _choice_list(choices):
    def parse(text):
        vals = text.split(",")
        bad = [v for v in vals if v not in choices]
        if bad:
            raise argparse.ArgumentTypeError(f"{bad[0]!r} is not one of {', '.join(choices)}")
        return vals

    return parse


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="jaxsmc", description="Sliding-mode quadrotor simulator and gain tuner.", formatter_class=_Fmt
    )
    parser.add_argument("--version", action="version", version=f"jaxsmc {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    common = _common()
    dist = distributed_options()

    p = sub.add_parser(
        "simulate",
        parents=[common],
        formatter_class=_Fmt,
        help="one closed-loop run: trajectory.npz, metrics.json, figures",
        description="Simulate one controller; writes DIR/trajectory.npz (t, x, U, e, "
        "S, zeta1, valid), DIR/metrics.json, DIR/config.toml (the resolved config, "
        "usable with --config) and the figures.",
    )
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.set_defaults(func=C.cmd_simulate)

    p = sub.add_parser(
        "show-config",
        parents=[common],
        formatter_class=_Fmt,
        help="print the resolved config, each value with where it came from",
        description="Resolve a preset or config file (its extends chain), a gains file and --set "
        "overrides, validate, and print the result as TOML with the source of every value "
        "(a preset, a file, the gains file, --set, or the schema's default). Computes nothing.",
    )
    p.set_defaults(func=C.cmd_show_config)

    p = sub.add_parser(
        "airframe",
        formatter_class=_Fmt,
        help="start a new airframe: jaxsmc airframe init FILE --from crazyflie",
        description="jaxsmc airframe init FILE --from SOURCE writes a starting airframe file that "
        "extends SOURCE (a packaged preset, a config file, or drone-models:NAME, an identified "
        "parameter set of the drone-models package on the --base preset), with its plant and "
        "rotor values, units and start gains scaled to its motors. --set changes values before "
        "it is written; the file is written only if it loads (it must hover).",
    )
    asub = p.add_subparsers(dest="action", required=True, metavar="ACTION")
    q = asub.add_parser("init", formatter_class=_Fmt, help="write a starting airframe file")
    q.add_argument("file", metavar="FILE", help="the new file (NAME.toml; must not exist)")
    q.add_argument(
        "--from", dest="source", default="crazyflie", help="preset, config file or drone-models:NAME"
    )
    q.add_argument("--base", default=None, help="the preset a drone-models set flies on (default crazyflie)")
    _set_option(q, "values of the new airframe, e.g. plant.m=0.25 actuator.tau_up=0.05")
    q.set_defaults(func=C.cmd_airframe_init)

    p = sub.add_parser(
        "compare",
        parents=[common],
        formatter_class=_Fmt,
        help="the paper's comparison of ASTITSMC, ASTLSMC and ASTTSMC, or any controllers on "
        "the same scenarios",
        description="Run the three surfaces on one config; writes figures (a)-(g), "
        "table.md, table.csv, metrics.json and config.toml into DIR. With --controllers "
        "NAME[:GAINS],... (surfaces itsmc, lsmc, tsmc or a controller kind such as pid, each with "
        "an optional gains file) and --scenarios N, every controller is evaluated on the same N "
        "scenarios of --family into DIR/<controller>/ and DIR/table.md holds the joint table "
        "(failures, tracking, chattering, effort, saturation, worst scenario).",
    )
    p.add_argument(
        "--controllers",
        default=None,
        metavar="NAME[:GAINS],...",
        help="controllers to compare (default: the three surfaces), e.g. itsmc,pid:gains.toml",
    )
    p.add_argument(
        "--scenarios", type=int, default=0, metavar="N", help="compare on N scenarios (0: one run)"
    )
    p.add_argument("--family", default="rest", help="scenario spec of --scenarios (packaged name or TOML)")
    p.add_argument("--split", default="test", help="split of --scenarios: train, val or test")
    p.add_argument("--seed", type=int, default=0, help="seed of --scenarios")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.set_defaults(func=C.cmd_compare)

    p = sub.add_parser(
        "evaluate",
        parents=[common, dist],
        formatter_class=_Fmt,
        help="batch evaluation over thousands of disturbance scenarios",
        description="Evaluate the controller on N scenarios of a split, sharded over "
        "devices and chunked; writes results.npz/csv (per scenario, with seed and "
        "family parameters), summary.json/md, ECDF and failure figures and replays of "
        "the worst scenarios. Finished chunks are kept in DIR/chunks: an interrupted "
        "run continues when the same command is run again.",
    )
    p.add_argument("--scenarios", type=int, required=True, metavar="N", help="number of scenarios")
    p.add_argument(
        "--family",
        default="mixed",
        metavar="SPEC.toml|NAME",
        help="scenario spec file or packaged family (mixed, paper, sines, gusts, steps, "
        "model, initial, noise)",
    )
    p.add_argument("--split", default="test", choices=["train", "val", "test"], help="scenario split")
    p.add_argument("--seed", type=int, default=0, help="root seed of the splits")
    p.add_argument(
        "--devices",
        type=int,
        default=None,
        metavar="K",
        help="devices to shard over (default: all; on a CPU one per core)",
    )
    p.add_argument(
        "--chunk", type=int, default=None, help="scenarios per chunk (default: from the memory budget)"
    )
    p.add_argument(
        "--memory-budget",
        type=int,
        default=2 << 30,
        metavar="BYTES",
        help="device memory to size chunks with",
    )
    p.add_argument(
        "--replays", type=int, default=3, metavar="K", help="re-simulate and draw the K worst scenarios"
    )
    p.add_argument(
        "--long",
        type=float,
        default=0.0,
        metavar="T",
        help="also the long-horizon check: rest starts over T s (at least 20; 0: none), adaptive "
        "gains and chattering at the end against the first 10 s (long_horizon.json)",
    )
    p.add_argument("--long-starts", type=int, default=8, metavar="N", help="starts of the long-horizon check")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.set_defaults(func=C.cmd_evaluate)

    p = sub.add_parser(
        "tune",
        parents=[_common(full_config=False), dist],
        formatter_class=_Fmt,
        help="tune the gains by gradient descent through the closed loop (main job)",
        description="Tune sliding-mode gains on training scenarios, validate with the "
        "exact controller, compare paper, tuned and gradient-free gains on held-out "
        "scenarios. Writes config.toml, history.csv, checkpoint.npz, gains.toml "
        "(use with --gains), heldout.json, report.md and figures into DIR. --set takes keys of "
        "the tuning config (optim.steps=10, scenarios.family=rest) and of the simulator "
        "(plant.m=0.03, appended to base.set).",
    )
    p.add_argument(
        "--config",
        metavar="FILE",
        default=None,
        help="tuning config TOML (default: the packaged default, tuning/default.toml)",
    )
    # no default value, so that --resume can tell a --out given from none
    p.add_argument(
        "--out", metavar="DIR", default=argparse.SUPPRESS, help=f"run directory (default: {C.TUNE_OUT})"
    )
    p.add_argument("--resume", metavar="DIR", default=None, help="continue an interrupted run")
    p.add_argument(
        "--quick",
        action="store_true",
        help="a small run that shows the whole pipeline (6 steps of 8 scenarios at the first "
        "horizon, 16 validation and 32 held-out scenarios, no baseline); --set applies after it",
    )
    p.add_argument("--devices", type=int, default=None, metavar="K", help="devices (default all)")
    p.set_defaults(func=C.cmd_tune, preset=None)

    p = sub.add_parser(
        "bench",
        parents=[common, dist],
        formatter_class=_Fmt,
        help="throughput of the paper closed loop, forward and gradient",
        description="Time the full paper closed loop on batches of paper-family "
        "scenarios: scenario-steps per second, forward and forward + reverse-mode "
        "gradient (segment checkpointing), compile time apart, peak memory, devices.",
    )
    p.add_argument(
        "--batches", type=_int_list, default=[1, 64, 1024, 4096, 16384], help="comma-separated batch sizes"
    )
    p.add_argument(
        "--dtypes",
        type=_choice_list(["float32", "float64"]),
        default=["float32", "float64"],
        help="comma-separated precisions",
    )
    p.add_argument(
        "--modes",
        type=_choice_list(["forward", "grad"]),
        default=["forward", "grad"],
        help="comma-separated modes",
    )
    p.add_argument(
        "--horizon",
        type=float,
        default=2.0,
        help="simulated seconds per scenario (sim.T), unless --set sim.T=... is given",
    )
    p.add_argument("--devices", type=int, default=None, metavar="K", help="devices (default all)")
    p.add_argument("--repeats", type=int, default=2, help="timed runs per case (best is kept)")
    p.add_argument(
        "--tile",
        type=int,
        default=None,
        metavar="N",
        help="scenarios rolled out together on one device, both modes (default: 512 forward, 256 gradient)",
    )
    p.add_argument(
        "--segment",
        type=int,
        default=0,
        metavar="L",
        help="gradient checkpoint segment in steps, a divisor of the step count "
        "(0: the divisor nearest its square root)",
    )
    p.add_argument("--json", action="store_true", help="print JSON rows instead of the table")
    p.set_defaults(func=C.cmd_bench)

    p = sub.add_parser(
        "attack",
        parents=[common, dist],
        formatter_class=_Fmt,
        help="search a bounded disturbance set for the worst scenarios of the gains",
        description="Maximise a cost of the closed loop over a bounded set of scenarios (per "
        "channel K sinusoids and J ramp steps with |d| <= D and |d'| <= D', model mismatch, "
        "initial offsets, noise level; docs/robustness.md) by projected gradient ascent from "
        "many starts, random search and CMA-ES at the same rollout budget. Writes "
        "DIR/worst/<method>_<rank>.toml (replay with jaxsmc replay FILE.toml), history.csv, "
        "table.md, summary.json and figures. Ctrl-C keeps the worst found so far; --resume "
        "continues.",
    )
    p.add_argument(
        "--bounds",
        metavar="SET.toml",
        default=None,
        help="disturbance set file (default: the defaults of docs/robustness.md)",
    )
    p.add_argument(
        "--D", dest="D", type=float, default=None, help="|d_i| bound on every channel (m/s^2, rad/s^2)"
    )
    p.add_argument("--D-rate", dest="D_rate", type=float, default=None, help="|d_i'| bound on every channel")
    p.add_argument(
        "--omega",
        type=float,
        nargs=2,
        default=None,
        metavar=("LO", "HI"),
        help="sinusoid frequency range (rad/s)",
    )
    p.add_argument("--K", type=int, default=None, help="sinusoids per channel")
    p.add_argument("--J", type=int, default=None, help="ramp steps per channel")
    p.add_argument("--cost", default="itae", help="itae, ise, peak, divergence or chatter")
    p.add_argument(
        "--method", default="gradient,random,cmaes", help="comma-separated: gradient, random, cmaes"
    )
    p.add_argument("--budget", type=int, default=4096, help="scenario-rollouts per method")
    p.add_argument(
        "--starts", type=int, default=256, help="batch size: starts of the gradient, population of the others"
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the starts and samples")
    p.add_argument("--keep", type=int, default=5, help="worst scenarios kept and exported per method")
    p.add_argument("--lr", type=float, default=0.1, help="gradient step, a share of each coordinate's range")
    p.add_argument("--sigma0", type=float, default=0.2, help="CMA-ES initial step in the unit box")
    p.add_argument("--popsize", type=int, default=0, help="CMA-ES population per instance (0: 4 + 3 ln n)")
    p.add_argument("--devices", type=int, default=None, metavar="K", help="devices (default all)")
    p.add_argument("--resume", action="store_true", help="continue the interrupted attack in --out")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.set_defaults(func=C.cmd_attack)

    p = sub.add_parser(
        "export",
        parents=[common],
        formatter_class=_Fmt,
        help="the controller step as dependency-free C99, for a flight controller",
        description="Write the discrete controller step of the config (its controller, gains, "
        "nominal airframe and mixer) as C99: jaxsmc_ctrl.h/.c (jsmc_init, jsmc_step once per "
        "controller sample), jaxsmc_gains.h (every number, float64) and jaxsmc_replay.c (runs the "
        "step on recorded inputs). docs/export.md maps its units to the Crazyflie firmware's and "
        "PX4's interfaces.",
    )
    p.add_argument("--to", default="c", help="the language (c)")
    p.add_argument("out", metavar="DIR", help="output directory")
    p.set_defaults(func=C.cmd_export)

    p = sub.add_parser(
        "replay",
        formatter_class=_Fmt,
        help="re-run one scenario of an evaluation, or an attack's exported scenario, with its trajectory",
    )
    p.add_argument(
        "dir",
        metavar="DIR|FILE.toml",
        help="an evaluate output directory, or a scenario file of jaxsmc attack",
    )
    p.add_argument("--scenario", type=int, default=None, metavar="I", help="scenario index (with DIR)")
    p.add_argument("--out", default=None, metavar="DIR", help="output directory (default DIR/replay_I)")
    p.set_defaults(func=C.cmd_replay)

    p = sub.add_parser(
        "launch",
        formatter_class=_Fmt,
        help="start N processes of a command on this machine, as one distributed run",
        description="Start N processes of `jaxsmc COMMAND ... --distributed` on this machine "
        "(a free local port as the coordinator, JAX_NUM_CPU_DEVICES=K each), prefix their "
        "output with [i], and stop them all when one fails; exits with the failing "
        "process's code. Example: jaxsmc launch -n 2 -- evaluate --scenarios 4096 --out out/e",
    )
    p.add_argument("-n", "--processes", type=int, required=True, metavar="N", help="processes to start")
    p.add_argument("--cpu-devices", type=int, default=1, metavar="K", help="XLA CPU devices of each process")
    p.add_argument("--port", type=int, default=None, help="coordinator port (default: a free one)")
    p.add_argument("child", nargs=argparse.REMAINDER, metavar="-- COMMAND ...", help="the command to run")
    p.set_defaults(func=C.cmd_launch)
    return parser
