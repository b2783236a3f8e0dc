"""Long-horizon check of a preset's gains: do the adaptive gains stay bounded, does chattering stay?

The check of :mod:`jaxsmc.batch.long_horizon` (also ``jaxsmc evaluate --long T`` and the tuning
config's ``eval.long_T``) on a preset with overrides and a gains file: ``--starts`` rest starts
under the paper's sine disturbance for ``--T`` seconds; prints the failures, the largest adaptive
gain zeta1 at 10 s and at the end, and the chattering of U2 + U3 over the last 10 s against the
first 10 s.

    python tuning/long_horizon.py --preset crazyflie --T 60 --starts 8
    python tuning/long_horizon.py --preset crazyflie --set controller.switching=adaptive_st
"""

from __future__ import annotations

import argparse
import json


def measure(preset: str, overrides: list[str], T: float, starts: int, seed: int, gains=None) -> dict:
    import jaxsmc
    from jaxsmc.batch import long_horizon as LH

    raw = jaxsmc.load(preset, overrides=[*overrides, f"sim.T={T}"], gains_file=gains)
    return LH.check(jaxsmc.build(raw), starts, seed=seed)


def main(argv=None):
    from jaxsmc.batch import long_horizon as LH

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="crazyflie")
    ap.add_argument("--set", action="append", default=[], dest="overrides", metavar="KEY=VALUE")
    ap.add_argument("--gains", default=None, help="a gains TOML file applied to the preset")
    ap.add_argument("--T", type=float, default=60.0)
    ap.add_argument("--starts", type=int, default=8)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", action="store_true", help="print the measurement as JSON")
    a = ap.parse_args(argv)
    r = measure(a.preset, a.overrides, a.T, a.starts, a.seed, a.gains)
    print(json.dumps(r) if a.json else f"{a.preset} {' '.join(a.overrides)}: {LH.line(r)}")


if __name__ == "__main__":
    main()
