"""Starting gains for an airframe: the paper gains rescaled by the airframe's bandwidth.

The ITSMC surface with gamma near 1 makes each channel e'' + lam2 e' + lam1 e = 0 (eq. 5), a second-order
loop of natural frequency sqrt(lam1) and damping lam2 / (2 sqrt(lam1)). The paper's gains put the
position loop at sqrt(90) = 9.5 rad/s and the attitude loop at sqrt(80) = 8.9 rad/s: faster than rotors
with a motor time constant tau can follow. Here the attitude loop gets w_a = 1 / (4 tau) and the
position loop w_p = w_a / 2.5 (a cascade needs its inner loop a few times faster); with the ratio
r = w / w_paper per group, lam1 scales by r^2 (a frequency squared), lam2, eps, zetam and eta by r (rates),
and the exponents, mu, tau and zeta1_0 are kept.

    python tuning/airframe_start.py --preset crazyflie        # prints a [gains] table
"""

from __future__ import annotations

import argparse
import math

import jaxsmc

SCALE_SQ = ("lam1",)
SCALE = ("lam2", "eps", "zetam", "eta")


def start_gains(paper: dict, tau: float) -> dict:
    """The paper's ``[gains]`` rescaled for motors of time constant ``tau`` (s)."""
    w_a = 1.0 / (4.0 * tau)
    w_p = w_a / 2.5
    out = {}
    for key, vals in paper.items():
        if key in SCALE_SQ + SCALE:
            new = []
            for i, v in enumerate(vals):
                w_paper = math.sqrt(paper["lam1"][i])
                r = (w_p if i < 3 else w_a) / w_paper
                new.append(round(v * (r * r if key in SCALE_SQ else r), 3))
            out[key] = new
        else:
            out[key] = vals
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="paper-rotors")
    args = ap.parse_args()
    raw = jaxsmc.load(args.preset)
    paper = jaxsmc.load("paper")["gains"]
    gains = start_gains(paper, raw["actuator"]["tau_up"])
    print(
        f"[gains]  # the paper gains rescaled for tau = {raw['actuator']['tau_up']:g} s "
        "(tuning/airframe_start.py)"
    )
    for key, vals in gains.items():
        print(f"{key} = {vals}")


if __name__ == "__main__":
    main()
