"""The transfer table: gains flown on airframes and horizons they were not tuned on.

Each row is a controller with its gains (a label, ``--set`` overrides, a gains file); each column
group one test, all on the exact controller, ``--n`` scenarios of the ``test`` split:

* ``nominal``: the preset's airframe, starts at rest under the paper's sine disturbance;
* ``family``: the airframe drawn from a scenario spec (``--family``, the tuning's);
* ``held-out``: the held-out spec (``--heldout``), drawn on the test split;
* ``identified``: the nominal starts on another identified parameter set (``--identified``, a list of
  ``--set`` overrides: another identification of the same airframe that the tuning never saw);
* ``60 s``: ``--long`` starts at rest on the nominal airframe over 60 s: failures, the largest zeta1
  at the end and the chattering of the last 10 s over the first 10 s' (median)
  (:mod:`jaxsmc.batch.long_horizon`);
* ``attack``: the worst case that ``jaxsmc attack`` finds in the set ``--attack`` (a disturbance set
  with an ``[airframe]`` table) with the gradient method, ``--attack-budget`` rollouts in batches of
  64, on the ``divergence`` cost (below 1: no failure found, the margin; above 1: a failure at
  t = (2 - c) T).

Per test: failure rate (divergence or a tumble), position ITAE mean, chattering (U2 + U3 total
variation, N m/s, mean) and the share of samples with the rotors saturated.

    python tuning/transfer.py --preset crazyflie --row "shipped::" \\
        --row "start::tuning/gains/crazyflie-airframe-start.toml" --out docs/transfer-crazyflie.md
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

import numpy as np

REST = {"rest": {"offset": [-1.0, 1.0]}, "paper": {"amplitude": [0.0, 1.0]}}


def measure(preset: str, over: list, gains: str | None, spec: dict, n: int, T: float, seed: int) -> dict:
    import jaxsmc
    from jaxsmc.batch import evaluate as E
    from jaxsmc.batch import families

    raw = jaxsmc.load(preset, overrides=[*over, f"sim.T={T}"], gains_file=gains or None)
    spec = families.validate_spec(spec)
    families.check_airframe(spec, raw)
    _, m = E.evaluate(jaxsmc.build(raw), spec, n=n, seed=seed, split="test")
    ok = ~np.asarray(m.diverged)
    mean = lambda v: float(np.mean(v[ok])) if ok.any() else float("nan")  # noqa: E731
    return {
        "failure": float(1 - ok.mean()),
        "itae": mean(np.asarray(m.itae)[:3].sum(0)),
        "chatter": mean(np.asarray(m.tv_rate)[1:3].sum(0)),
        "sat": mean(np.asarray(m.sat_share)[0]),
    }


def attack(preset: str, over: list, gains: str | None, bounds: str, budget: int, seed: int) -> dict:
    import tempfile

    import jaxsmc
    from jaxsmc.robust import set_toml
    from jaxsmc.workflows import attack_job as AJ

    raw = jaxsmc.load(preset, overrides=over, gains_file=gains or None)
    with tempfile.TemporaryDirectory() as out:
        res = AJ.run_attack(
            raw,
            out,
            dset=set_toml.load_set(bounds),
            cost="divergence",
            methods=("gradient",),
            budget=budget,
            starts=64,
            seed=seed,
            keep=1,
            figures=False,
            log=lambda s: None,
        )
    c = res["worst"]["gradient"]
    return {"worst": c, "t_fail": (2 - c) * float(raw["sim"]["T"]) if c > 1 else None}


def _row(text: str) -> tuple[str, list[str], str]:
    """``LABEL:SET;SET:GAINS`` (``--set`` overrides separated by ';'; an empty part is none)."""
    label, over, gains = (text.split(":", 2) + ["", ""])[:3]
    return label, [o for o in over.split(";") if o], gains


def main(argv=None):
    import jaxsmc
    from jaxsmc.batch import evaluate as E
    from jaxsmc.batch import families
    from jaxsmc.batch import long_horizon as LH

    E.configure_cpu_devices()
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", required=True)
    ap.add_argument("--row", action="append", required=True, metavar="LABEL:SET;SET:GAINS")
    ap.add_argument("--family", default=None, help="the tuning's scenario spec")
    ap.add_argument("--heldout", default=None, help="the held-out scenario spec")
    ap.add_argument("--identified", default=None, help="';'-separated overrides of another identification")
    ap.add_argument("--n", type=int, default=1024)
    ap.add_argument("--T", type=float, default=10.0)
    ap.add_argument("--long", type=int, default=8, help="starts of the 60 s check (0: none)")
    ap.add_argument("--attack", default=None, metavar="SET.toml", help="attack set (none: no attack column)")
    ap.add_argument("--attack-budget", type=int, default=1280, help="gradient attack rollouts")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=None, help="Markdown file, rewritten after every row")
    a = ap.parse_args(argv)
    tests = [("nominal", REST, [])]
    if a.family:
        tests.append(("family", families.load_spec(a.family), []))
    if a.heldout:
        tests.append(("held-out", families.load_spec(a.heldout), []))
    if a.identified:
        tests.append(("identified", REST, a.identified.split(";")))
    head = " | ".join(f"{t} fail | {t} ITAE | {t} chatter | {t} sat" for t, _, _ in tests)
    command = " ".join(
        shlex.quote(x) for x in ["python", "transfer.py", *(sys.argv[1:] if argv is None else argv)]
    )
    lines = [
        f"# Transfer table: `{a.preset}`",
        "",
        f"`{a.preset}`: {a.n} scenarios a test (test split, seed {a.seed}), {a.T:g} s; 60 s: {a.long} "
        f"starts (`python tuning/transfer.py`, see its docstring). Reproduce, from `tuning/`:",
        "",
        f"```bash\n{command}\n```",
        "",
        f"| gains | {head} | 60 s fail | 60 s max zeta1 | 60 s chatter last/first |"
        + (" attack worst |" if a.attack else ""),
        "|---|" + "---|" * (4 * len(tests) + 3 + bool(a.attack)),
    ]
    for text in a.row:
        label, over, gains = _row(text)
        cells = []
        for _, spec, extra in tests:
            r = measure(a.preset, over + extra, gains, spec, a.n, a.T, a.seed)
            cells += [f"{r['failure']:.1%}", f"{r['itae']:.3g}", f"{r['chatter']:.3g}", f"{r['sat']:.1%}"]
        if a.long:
            raw = jaxsmc.load(a.preset, overrides=[*over, "sim.T=60"], gains_file=gains or None)
            lh = LH.check(jaxsmc.build(raw), a.long, seed=a.seed)
            z, med = lh["zeta1_end"], lh["chatter_ratio_median"]
            cells += [
                f"{lh['failed']}/{a.long}",
                f"{max(z):.3g}" if z else "-",
                f"{med:.3g}" if lh["failed"] == 0 else "-",
            ]
        if a.attack:
            w = attack(a.preset, over, gains, a.attack, a.attack_budget, a.seed)
            cells.append(f"{w['worst']:.3g}" + (f" (fails at {w['t_fail']:.1f} s)" if w["t_fail"] else ""))
        line = f"| {label} | " + " | ".join(cells) + " |"
        print(line, flush=True)
        lines.append(line)
        if a.out:
            Path(a.out).write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
