"""The ``jaxsmc`` commands, each a thin wrapper over one job of :mod:`jaxsmc.workflows`: the
parsed arguments become validated inputs, the job runs, its result is printed. Bad input raises
:class:`~jaxsmc.sim.config.ConfigError` before anything is written."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

from .. import workflows as W
from ..distributed import supervise
from ..sim.config import ConfigError, load
from ..sim.files import read_toml
from ..tuner.config import TuneConfig, TuningError, default_config, validate

TUNE_OUT = "runs/tune"  # the run directory of ``jaxsmc tune`` without --out


def out_dir(path) -> Path:
    """``--out`` as a path, checked before any computation: :class:`ConfigError` when it, or the
    nearest part of it that exists, is not a directory, or is one this process cannot write to."""
    out = Path(path)
    for p in (out, *out.parents):
        if p.exists():
            where = "" if p == out else f" {p}"
            if not p.is_dir():
                raise ConfigError(f"--out {out}:{where} is a file, not a directory")
            if not os.access(p, os.W_OK | os.X_OK):
                raise ConfigError(f"--out {out}:{where} is not writable (permission denied)")
            break
    return out


def _raw(args):
    return load(
        args.preset,
        file=args.config,
        overrides=args.overrides,
        gains_file=args.gains,
        surface=args.surface,
        strict=getattr(args, "strict", False),
    )


def _say(paths, t0):
    for p in paths:
        print(f"wrote {p}")
    print(f"done in {time.perf_counter() - t0:.1f} s")


def _status(m: dict) -> str:
    return f"diverged at t = {m['t_div']:.3f} s" if m["diverged"] else "no divergence"


def cmd_simulate(args):
    out = out_dir(args.out)
    raw = _raw(args)
    t0 = time.perf_counter()
    res = W.run_simulate(raw, out, figures=not args.no_figures)
    m = res["metrics"]
    print(
        f"{res['label']}: {_status(m)}; position RMSE (m) "
        + ", ".join(f"{c}={m['errors'][c]['rmse']:.4g}" for c in "xyz")
    )
    _say(res["paths"], t0)


def cmd_airframe_init(args):
    from ..airframe import write_airframe

    res = write_airframe(args.file, args.source, base=args.base, overrides=args.overrides)
    raw = res["raw"]
    a, pl = raw["actuator"], raw["plant"]
    if a.get("kind") == "rotors":
        tw = 4 * a["kf"] * a["w_max"] ** 2 / (pl["m"] * pl["g"])
        print(
            f"{args.file}: {pl['m'] * 1000:g} g, thrust-to-weight {tw:.3g}, motors {a['tau_up'] * 1000:g} ms"
        )
    if res["info"]:
        print(
            f"thrust curve: kf w^2 fits drone-models' within {100 * res['info']['kf_fit_error']:.2f} % over "
            f"{res['info']['rpm'][0]:.0f}-{res['info']['rpm'][1]:.0f} rpm"
        )
    for f in res["paths"]:
        print(f"wrote {f}")
    print(f"next: jaxsmc simulate --preset {args.file} --out out/{Path(args.file).stem}")


def cmd_show_config(args):
    from ..io import _toml_value
    from ..sim.config import resolve_source

    raw = _raw(args)  # validated: every error named before anything is printed
    _, sources = resolve_source(args.preset, args.config)
    gains = read_toml(args.gains, "gains file").get("gains", {}) if args.gains else {}
    overridden = {o.split("=", 1)[0].strip() for o in args.overrides}
    for section, table in raw.items():
        print(f"[{section}]")
        for key, value in table.items():
            if f"{section}.{key}" in overridden:
                where = "--set"
            elif section == "gains" and key in gains:
                where = f"gains file {args.gains}"
            else:
                where = sources.get((section, key), "default")
            print(f"{key} = {_toml_value(value)}  # {where}")
        print()


def cmd_compare(args):
    from ..workflows import compare_set as CS

    if args.controllers and (args.gains or args.surface):
        raise ConfigError("--controllers takes each one's gains (NAME:GAINS); drop --gains and --surface")
    out = out_dir(args.out)
    raw = _raw(args)
    t0 = time.perf_counter()
    raws = None
    if args.controllers:
        raws = CS.resolve(args.preset, args.config, args.overrides, CS.parse_controllers(args.controllers))
    if args.scenarios < 0:
        raise ConfigError(f"--scenarios must be positive, got {args.scenarios}")
    if args.scenarios:
        if raws is None:  # the three surfaces
            raws = CS.resolve(
                args.preset, args.config, args.overrides, CS.parse_controllers("itsmc,lsmc,tsmc")
            )
        res = CS.run_compare_set(
            raws,
            out,
            scenarios=args.scenarios,
            family=args.family,
            split=args.split,
            seed=args.seed,
            devices=getattr(args, "devices", None),
            figures=not args.no_figures,
            progress=_progress_printer("chunks"),
        )
        print(res["table"])
        _say(res["paths"], t0)
        return
    res = W.run_compare(raw, out, raws=raws)
    for name, m in res["metrics"].items():
        conv = [m["errors"][c]["conv_time"] for c in "xyz"]
        conv_s = "not converged" if None in conv else f"{max(conv):.3f} s"
        print(
            f"{name:9s} "
            + (
                f"DIVERGED at t = {m['t_div']:.3f} s"
                if m["diverged"]
                else f"position converged (|e| < tol) by {conv_s}"
            )
        )
    _say(res["paths"], t0)


def _progress_printer(label):
    tty = sys.stderr.isatty() or os.environ.get(supervise.TTY) == "1"

    def show(p):
        frac = p.done / p.total
        eta = p.elapsed / frac * (1 - frac) if frac > 0 else float("nan")
        bar = "#" * int(30 * frac)
        start, end = ("\r", "") if tty else ("", "\n")
        sys.stderr.write(
            f"{start}{label} [{bar:<30s}] {p.done}/{p.total} {p.elapsed:6.1f} s, ETA {eta:5.1f} s{end}"
        )
        if tty and p.done == p.total:
            sys.stderr.write("\n")
        sys.stderr.flush()

    return show


def cmd_evaluate(args):
    out = out_dir(args.out)
    raw = _raw(args)
    t0 = time.perf_counter()
    try:
        res = W.run_evaluate(
            raw,
            out,
            scenarios=args.scenarios,
            family=args.family,
            split=args.split,
            seed=args.seed,
            devices=args.devices,
            chunk=args.chunk,
            memory_budget=args.memory_budget,
            replays=args.replays,
            long_T=args.long,
            long_starts=args.long_starts,
            progress=_progress_printer("chunks"),
        )
    except W.EvaluationInterrupted as stop:
        sys.stderr.write(f"\ninterrupted: {stop}; run the same command again to continue\n")
        raise SystemExit(130) from None
    summ = res["summary"]
    rmse = summ["metrics"]["rmse.position"]
    print(
        f"{summ['n']} scenarios: failure rate {summ['failure_rate']:.2%} ({summ['n_diverged']} "
        f"diverged); position RMSE p50 {rmse['p50']:.4g}, p95 {rmse['p95']:.4g}"
    )
    print("worst: " + "; ".join(f"#{i} ({why})" for i, why in res["worst"]))
    print(f"replay one: jaxsmc replay {out} --scenario {res['worst'][0][0]}")
    _say(res["paths"], t0)


def cmd_export(args):
    from ..export import check_exportable, export_c

    if args.to != "c":
        raise ConfigError(f"--to: {args.to!r} has no exporter (known: c)")
    raw = _raw(args)
    kind = check_exportable(raw)  # before anything is written
    out = out_dir(args.out)
    t0 = time.perf_counter()
    paths = export_c(raw, out)
    label = W.experiment.controller_label(raw)
    print(f"{label} ({kind}) as C99 in {out}: compile with  cc -std=c99 -O2 -c jaxsmc_ctrl.c")
    _say(paths, t0)


def cmd_replay(args):
    out = None if args.out is None else out_dir(args.out)
    t0 = time.perf_counter()
    if args.dir.endswith(".toml"):  # a scenario file of jaxsmc attack
        if args.scenario is not None:
            raise ConfigError("--scenario goes with an evaluation directory, not a scenario file")
        res = W.run_replay_scenario(args.dir, out)
        print(
            f"{args.dir}: {_status(res['metrics'])}; {res['cost']} {res['value']:.10g} "
            f"(reported {res['reported']:.10g})"
        )
        _say(res["paths"], t0)
        return
    if args.scenario is None:
        raise ConfigError("--scenario I is required with an evaluation directory")
    res = W.run_replay(args.dir, args.scenario, out)
    print(f"scenario {args.scenario}: {_status(res['metrics'])}")
    _say(res["paths"], t0)


def attack_set(args):
    """The disturbance set of ``jaxsmc attack``: ``--bounds`` (or the defaults) with the bound
    flags on top."""
    from ..robust import set_toml

    return set_toml.with_flags(
        set_toml.load_set(args.bounds),
        D=args.D,
        D_rate=args.D_rate,
        omega=None if args.omega is None else tuple(args.omega),
        K=args.K,
        J=args.J,
    )


def cmd_attack(args):
    out = out_dir(args.out)
    raw = _raw(args)
    dset = attack_set(args)
    methods = tuple(m.strip() for m in args.method.split(",") if m.strip())
    t0 = time.perf_counter()

    def show(row, total):
        sys.stderr.write(
            f"  {row['method']}: {row['rollouts']}/{total} rollouts, worst {args.cost} "
            f"{row['worst']:.5g}, {row['seconds']:.1f} s\n"
        )

    try:
        res = W.run_attack(
            raw,
            out,
            dset=dset,
            cost=args.cost,
            methods=methods,
            budget=args.budget,
            starts=args.starts,
            seed=args.seed,
            keep=args.keep,
            lr=args.lr,
            sigma0=args.sigma0,
            popsize=args.popsize,
            devices=args.devices,
            resume=args.resume,
            figures=not args.no_figures,
            progress=show,
        )
    except W.AttackStopped as stop:
        sys.stderr.write(
            f"\ninterrupted: {stop}; continue with the same command and --resume "
            f"(jaxsmc attack ... --out {out} --resume)\n"
        )
        raise SystemExit(130) from None
    print(res["table"])
    _say(res["paths"], t0)


def cmd_bench(args):
    if not args.overrides or not any(o.startswith("sim.T=") for o in args.overrides):
        args.overrides = [*args.overrides, f"sim.T={args.horizon}"]
    raw = _raw(args)
    log = (
        (lambda r: None)
        if args.json
        else (
            lambda r: sys.stderr.write(
                f"  {r['dtype']} batch {r['batch']} {r['mode']}: {r['rate']:.3g} scenario-steps/s\n"
            )
        )
    )
    res = W.run_bench(
        raw,
        args.batches,
        args.dtypes,
        args.modes,
        devices=args.devices,
        repeats=args.repeats,
        tile=args.tile,
        segment=args.segment,
        log=log,
    )
    if args.json:
        print(res["json"])
    else:
        print(res["title"])
        print(res["table"])


def tune_config(args) -> TuneConfig:
    """The tuning config of ``jaxsmc tune``: the file (or the packaged default) with the shared
    options applied to its [base]: --preset, --surface, --gains (start gains) and --set, whose
    keys of a tuning section (``optim.steps=10``) set the tuning config and the others
    (``plant.m=0.03``) the simulator's (appended to ``base.set``); then ``--quick``'s size."""
    from ..tuner import config as TC

    raw = read_toml(args.config, "tuning config") if args.config else default_config().to_dict()
    base = raw.setdefault("base", {})
    if args.preset_given:
        base["preset"] = args.preset
    if args.surface:
        base["surface"] = args.surface
    own = [o for o in args.overrides if o.partition(".")[0].strip() in TC.SCHEMA]
    sim = [o for o in args.overrides if o not in own]
    if sim:
        base["set"] = list(base.get("set", [])) + sim
    if args.gains:
        base["gains"] = str(args.gains)
    if getattr(args, "quick", False):
        raw = TC.quick(raw)
    return validate(TC.apply_tuning_overrides(raw, own))


def tune_inputs(args) -> tuple[TuneConfig, Path]:
    """The validated tuning config and run directory of ``jaxsmc tune``: a new run's (the config
    of :func:`tune_config`, ``--out``) or, with ``--resume DIR``, the run in DIR (its own
    config.toml; ``--config``, if given, must be the same)."""
    given_out = getattr(args, "out", None)
    if not args.resume:
        out = out_dir(TUNE_OUT if given_out is None else given_out)
        tc = tune_config(args)
        if (out / "checkpoint.npz").exists():
            raise ConfigError(f"{out} already holds a tuning run; continue it with --resume {out}")
        return tc, out
    if args.preset_given or args.surface or args.overrides or args.gains or getattr(args, "quick", False):
        raise ConfigError(
            "--resume takes every setting from DIR/config.toml; drop --preset, --surface, --set, "
            "--gains and --quick"
        )
    rdir = Path(args.resume)
    if not (rdir / "config.toml").exists():
        raise ConfigError(f"--resume {rdir}: not a tuning run directory (no config.toml)")
    tc = validate(read_toml(rdir / "config.toml", "tuning config"))
    if args.config and validate(read_toml(args.config, "tuning config")) != tc:
        raise ConfigError(f"--resume {rdir}: that run was made with another config than {args.config}")
    if given_out is not None and Path(given_out) != rdir:
        raise ConfigError("--resume continues in its own directory; leave --out out")
    return tc, rdir


def _step_printer():
    """The tuning's progress line of each step; its ETA comes from the steps after the first one
    this process ran (the first carries the compilation)."""
    first: dict = {}

    def line(row, total):
        el = row["wall_s"]
        first.setdefault("step", row["step"])
        first.setdefault("wall", el)
        done = row["step"] - first["step"]
        eta = (
            f"ETA {(el - first['wall']) / done * (total - row['step']):5.1f} s"
            if done
            else "ETA after the next step"
        )
        val = "" if row["val_total"] is None else f" val {row['val_total']:.3f}"
        sys.stderr.write(
            f"step {row['step']:3d}/{total} T={row['horizon']:g}s loss {row['loss']:.4f} "
            f"(tracking {row['tracking']:.3f}, chatter {row['chatter']:.3f}){val} "
            f"skipped {row['skipped']}  {el:6.1f} s, {eta}\n"
        )

    return line


def cmd_tune(args):
    tc, out = tune_inputs(args)
    t0 = time.perf_counter()
    try:
        res = W.run_tune(
            tc,
            out,
            resume=bool(args.resume),
            devices=args.devices,
            progress=_step_printer(),
            status=lambda line: sys.stderr.write(line + "\n"),
        )
    except TuningError as err:
        sys.stderr.write(f"jaxsmc tune: {err}\n")
        raise SystemExit(1) from None
    except KeyboardInterrupt:
        sys.stderr.write(f"\ninterrupted: continue with  jaxsmc tune --resume {out}\n")
        raise SystemExit(130) from None
    print(res["markdown"])
    _say(res["paths"], t0)


def cmd_launch(args):
    from ..distributed.launch import launch
    from .parser import build_parser

    child = args.child[1:] if args.child[:1] == ["--"] else args.child
    if args.processes < 1:
        raise ConfigError(f"-n must be at least 1, got {args.processes}")
    if args.cpu_devices < 1:
        raise ConfigError(f"--cpu-devices must be at least 1, got {args.cpu_devices}")
    if not child:
        raise ConfigError("no command to launch: jaxsmc launch -n N -- COMMAND ...")
    parsed = build_parser().parse_args(child)  # bad arguments of the command: exit 2 here
    if not hasattr(parsed, "distributed") or parsed.command == "launch":
        raise ConfigError(f"{parsed.command!r} does not run on several processes")
    code = launch(child, args.processes, cpu_devices=args.cpu_devices, port=args.port)
    if code:
        raise SystemExit(code)
