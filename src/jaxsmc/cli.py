"""Command-line interface ``jaxsmc``.

Every command shares ``--preset``, ``--config``, ``--surface``, ``--x64``, ``--set`` and
``--gains``. Bad input exits with code 2 and a one-line reason, before anything is written.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from .config import ConfigError, SURFACES


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit code 2
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)


class _Fmt(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    pass


def _common() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(add_help=False)
    g = p.add_argument_group("configuration (shared by every command)")
    g.add_argument("--preset", default="paper", help="packaged preset name")
    g.add_argument("--config", metavar="FILE", default=None,
                   help="a full TOML config instead of a preset")
    g.add_argument("--surface", choices=sorted(SURFACES), default=None,
                   help="sliding surface (default: the preset's controller.surface)")
    g.add_argument("--x64", action="store_true", help="simulate in float64 (default float32)")
    g.add_argument("--set", dest="overrides", metavar="KEY=VALUE", action="extend", nargs="+",
                   default=[], help="override a config field by dotted name, e.g. sim.T=5 "
                   "gains.lam1=[90,80,70,80,80,90] disturbance.amplitude=2 command_filter.wn=100")
    g.add_argument("--gains", metavar="FILE", default=None,
                   help="TOML file with a [gains] table (e.g. a tuning run's gains.toml)")
    return p


def _raw(args):
    from .config import load

    return load(args.preset, file=args.config, overrides=args.overrides, gains_file=args.gains,
                surface=args.surface)


def _say(paths, t0):
    for p in paths:
        print(f"wrote {p}")
    print(f"done in {time.perf_counter() - t0:.1f} s")


def cmd_simulate(args):
    raw = _raw(args)
    t0 = time.perf_counter()
    from . import experiment, plots
    from .io import atomic_write, toml_dumps, write_json, write_npz

    res = experiment.run(raw)
    out = Path(args.out)
    paths = [write_npz(out / "trajectory.npz", **{k: res[k] for k in ("t", "x", "U", "e", "S", "zeta1",
                                                                       "valid")}),
             write_json(out / "metrics.json", res["metrics"]),
             atomic_write(out / "config.toml", toml_dumps(raw))]
    label = experiment.SURFACE_LABELS[raw["controller"]["surface"]]
    if not args.no_figures:
        paths += plots.figures({label: res}, {"t": res["t"], "r": res["r"]}, out)
    m = res["metrics"]
    print(f"{label}: " + (f"diverged at t = {m['t_div']:.3f} s" if m["diverged"] else "no divergence")
          + "; position RMSE (m) " + ", ".join(f"{c}={m['errors'][c]['rmse']:.4g}" for c in "xyz"))
    _say(paths, t0)


def cmd_compare(args):
    raw = _raw(args)
    t0 = time.perf_counter()
    from . import experiment, plots
    from .io import atomic_write, toml_dumps, write_json

    results = experiment.compare(raw)
    out = Path(args.out)
    paths = experiment.write_tables(results, out, raw["sim"]["T"])
    paths.append(write_json(out / "metrics.json", {k: v["metrics"] for k, v in results.items()}))
    paths.append(atomic_write(out / "config.toml", toml_dumps(raw)))
    first = next(iter(results.values()))
    paths += plots.figures(results, {"t": first["t"], "r": first["r"]}, out)
    for name, res in results.items():
        m = res["metrics"]
        conv = [m["errors"][c]["conv_time"] for c in "xyz"]
        conv_s = "not converged" if None in conv else f"{max(conv):.3f} s"
        print(f"{name:9s} " + (f"DIVERGED at t = {m['t_div']:.3f} s" if m["diverged"]
                               else f"position converged (|e| < tol) by {conv_s}"))
    _say(paths, t0)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="jaxsmc", description="Sliding-mode quadrotor simulator and gain tuner.",
                     formatter_class=_Fmt)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    common = _common()

    p = sub.add_parser("simulate", parents=[common], formatter_class=_Fmt,
                       help="one closed-loop run: trajectory.npz, metrics.json, figures",
                       description="Simulate one controller; writes DIR/trajectory.npz (t, x, U, e, "
                       "S, zeta1, valid), DIR/metrics.json, DIR/config.toml (the resolved config, usable with --config) and the figures.")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("compare", parents=[common], formatter_class=_Fmt,
                       help="the paper's comparison of ASTITSMC, ASTLSMC and ASTTSMC",
                       description="Run the three surfaces on one config; writes figures (a)-(g), "
                       "table.md, table.csv, metrics.json and config.toml into DIR.")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.set_defaults(func=cmd_compare)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    prog = f"jaxsmc {args.command}"
    try:
        if getattr(args, "x64", False):
            import jax

            jax.config.update("jax_enable_x64", True)
        args.func(args)
    except ConfigError as err:
        sys.stderr.write(f"{prog}: error: {err}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write(f"{prog}: interrupted\n")
        return 130
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
