"""A/B timing of ``jaxsmc bench``: did a code change keep its speed?

Runs ``jaxsmc bench --json`` from two source trees, *base* (a git ref, checked out into a
temporary worktree) and *head* (the working tree as it is, or another ref), as separate
processes, and compares the run time of each (dtype, batch, mode) case.

Why it measures this way: on this host the speed of the same code swings by about ±25 % between
processes a minute apart, far more than most changes move it. So the two sides are run as
``--pairs`` interleaved pairs, alternating which goes first (A B, B A, A B, ...), and each pair's
head/base ratio is reported next to the ratio of the medians: a real change shows in every pair,
a swing of the host does not. The host load average is printed before and after for the same
reason. Each side gets its own fresh ``HOME``, hence its own persistent XLA compilation cache
(``~/.cache/jaxsmc/xla``): a shared cache would hand one side executables the other compiled, or
compile times the other paid. ``PYTHONPATH=<tree>/src`` comes before the editable install's path
entry, so each side imports its own tree; the path it imported is printed (``--check`` prints
only that).

    python benchmarks/ab_bench.py                        # b742dbb against the working tree
    python benchmarks/ab_bench.py --base HEAD~1 --pairs 5 --modes grad
    python benchmarks/ab_bench.py --base HEAD~1 --preset paper-rotors
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from contextlib import ExitStack, contextmanager
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RUN_CLI = "import sys; from jaxsmc.cli import main; sys.exit(main(sys.argv[1:]))"
WHERE = "import jaxsmc; print(jaxsmc.__file__)"


@contextmanager
def worktree(ref: str | None):
    """The source tree of ``ref`` (a detached temporary worktree, removed after), or the working
    tree itself for None."""
    if ref is None:
        yield ROOT
        return
    with tempfile.TemporaryDirectory(prefix="ab_bench_") as tmp:
        path = Path(tmp) / "tree"
        subprocess.run(
            ["git", "-C", str(ROOT), "worktree", "add", "--quiet", "--detach", str(path), ref], check=True
        )
        try:
            yield path
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(path)], check=False)


def side_env(tree: Path, home: str) -> dict:
    env = dict(
        os.environ,
        HOME=home,
        PYTHONPATH=os.pathsep.join([str(tree / "src"), *filter(None, [os.environ.get("PYTHONPATH")])]),
    )
    env.pop("JAX_COMPILATION_CACHE_DIR", None)
    return env


def imported_from(tree: Path, env: dict) -> str:
    """Where the side's process imports jaxsmc from; an error unless it is the side's own tree."""
    p = subprocess.run([sys.executable, "-c", WHERE], env=env, cwd=tree, capture_output=True, text=True)
    if p.returncode:
        raise SystemExit(f"ab_bench: jaxsmc does not import from {tree}:\n{p.stderr[-3000:]}")
    where = p.stdout.strip()
    if not Path(where).resolve().is_relative_to((tree / "src").resolve()):
        raise SystemExit(f"ab_bench: {tree} imports jaxsmc from {where}, not its own src/")
    return where


def bench(tree: Path, env: dict, args) -> dict:
    """One ``jaxsmc bench --json`` process: run seconds per (dtype, batch, mode)."""
    cmd = [
        sys.executable,
        "-c",
        RUN_CLI,
        "bench",
        "--batches",
        args.batches,
        "--dtypes",
        args.dtypes,
        "--modes",
        args.modes,
        "--repeats",
        str(args.repeats),
        "--horizon",
        str(args.horizon),
        "--json",
        *(["--preset", args.preset] if args.preset else []),
    ]
    p = subprocess.run(cmd, env=env, cwd=tree, capture_output=True, text=True)
    if p.returncode:
        raise SystemExit(f"ab_bench: bench in {tree} failed ({p.returncode}):\n{p.stderr[-3000:]}")
    return {(r["dtype"], r["batch"], r["mode"]): r["run_s"] for r in json.loads(p.stdout)}


def compare(times: dict) -> list[dict]:
    """One row per case: both sides' times (one per pair), the median ratio, the pair ratios and
    each side's gradient/forward ratio of medians."""
    med = {side: {k: statistics.median(v) for k, v in t.items()} for side, t in times.items()}
    rows = []
    for case in times["base"]:
        dtype, batch, mode = case
        base, head = times["base"][case], times["head"][case]
        fwd = (dtype, batch, "forward")
        row = dict(
            dtype=dtype,
            batch=batch,
            mode=mode,
            base_s=base,
            head_s=head,
            ratio=med["head"][case] / med["base"][case],
            pair_ratios=[h / b for b, h in zip(base, head)],
        )
        if mode == "grad" and fwd in times["base"]:
            row.update({f"{s}_grad_fwd": med[s][case] / med[s][fwd] for s in ("base", "head")})
        rows.append(row)
    return rows


def table(rows: list[dict]) -> str:
    def cells(r):
        yield f"{r['dtype']} {r['batch']} {r['mode']}"
        yield from (f"{min(r[k]):.3f}-{max(r[k]):.3f}" for k in ("base_s", "head_s"))
        yield f"{r['ratio']:.3f}"
        yield " ".join(f"{x:.3f}" for x in r["pair_ratios"])
        yield from (f"{r[k]:.2f}" if k in r else "" for k in ("base_grad_fwd", "head_grad_fwd"))

    head = ["case", "base (s)", "head (s)", "head/base", "pairs", "base grad/fwd", "head grad/fwd"]
    lines = [head, ["---"] * len(head), *map(list, map(cells, rows))]
    return "\n".join("| " + " | ".join(line) + " |" for line in lines)


def parse_args(argv):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--base", default="b742dbb", help="git ref of the base side")
    p.add_argument("--head", default=None, help="git ref of the head side (default: the working tree)")
    p.add_argument("--batches", default="4096", help="comma-separated batch sizes")
    p.add_argument("--dtypes", default="float32", help="comma-separated precisions")
    p.add_argument("--modes", default="forward,grad", help="comma-separated modes")
    p.add_argument("--pairs", type=int, default=3, help="interleaved A/B process pairs")
    p.add_argument("--repeats", type=int, default=3, help="timed runs per case in each process")
    p.add_argument("--horizon", type=float, default=2.0, help="simulated seconds per scenario")
    p.add_argument("--preset", default=None, help="the preset both sides time (default: bench's, paper)")
    p.add_argument("--json", action="store_true", help="print JSON instead of the table")
    p.add_argument("--check", action="store_true", help="only print where each side imports jaxsmc from")
    return p.parse_args(argv)


def main(argv=None) -> int:
    try:
        return ab(parse_args(argv))
    except KeyboardInterrupt:  # the worktrees and HOMEs are gone by now
        sys.stderr.write("ab_bench: interrupted\n")
        return 130


def ab(args) -> int:
    refs = {"base": args.base, "head": args.head}
    with ExitStack() as stack:
        trees = {s: stack.enter_context(worktree(ref)) for s, ref in refs.items()}
        envs = {
            s: side_env(
                trees[s], stack.enter_context(tempfile.TemporaryDirectory(prefix=f"ab_bench_home_{s}_"))
            )
            for s in trees
        }
        where = {s: imported_from(trees[s], envs[s]) for s in trees}
        label = {s: f"{s} {refs[s] or 'working tree'}: jaxsmc from {where[s]}" for s in trees}
        if args.check:
            print("\n".join(label.values()))
            return 0
        load = [os.getloadavg()]
        times = {"base": {}, "head": {}}
        for i in range(args.pairs):
            for side in ("base", "head") if i % 2 == 0 else ("head", "base"):
                for case, t in bench(trees[side], envs[side], args).items():
                    times[side].setdefault(case, []).append(t)
                sys.stderr.write(f"pair {i + 1}/{args.pairs} {side} done\n")
        load.append(os.getloadavg())
    rows = compare(times)
    if args.json:
        print(
            json.dumps(
                dict(
                    base=label["base"], head=label["head"], load_before=load[0], load_after=load[1], rows=rows
                ),
                indent=2,
            )
        )
    else:
        print("\n".join(label.values()))
        print(
            "load average (1, 5, 15 min): before "
            + " ".join(f"{x:.2f}" for x in load[0])
            + ", after "
            + " ".join(f"{x:.2f}" for x in load[1])
        )
        print(
            f"{args.pairs} interleaved pairs, jaxsmc bench --repeats {args.repeats} "
            f"--horizon {args.horizon:g}; times are each process's best run"
        )
        print(table(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
