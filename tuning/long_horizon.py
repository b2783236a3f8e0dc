"""Long-horizon check of a preset's gains: do the adaptive gains stay bounded, does chattering stay?

Flies ``--starts`` rest starts (offsets up to ``[scale] length`` per axis) under the paper's sine
disturbance (amplitude 1, 1 rad/s) for ``--T`` seconds and prints, per start and over all: the
largest adaptive gain zeta1 (over the six channels) at 10, 20, 40 s and the end, the chattering of
U2 + U3 (total variation per second, N m/s) over the first and the last 10 s and their ratio, and
the failures (divergence or tumble) with their times.

    python tuning/long_horizon.py --preset crazyflie --T 60 --starts 8
    python tuning/long_horizon.py --preset crazyflie --set plant.kind=rigid \\
        --set controller.switching=adaptive_st_proj --set gains.zeta1_max=3
"""

from __future__ import annotations

import argparse
import json

import numpy as np

WINDOW = 10.0  # s, the chattering windows at the start and the end


def measure(preset: str, overrides: list[str], T: float, starts: int, seed: int, gains=None) -> dict:
    import jax

    import jaxsmc
    from jaxsmc.batch import scenarios as S

    raw = jaxsmc.load(preset, overrides=[*overrides, f"sim.T={T}"], gains_file=gains)
    cfg = jaxsmc.build(raw)
    spec = S.validate_spec({"rest": {"offset": [-1.0, 1.0]}, "paper": {"amplitude": [1.0, 1.0]}})
    sc = S.sample(S.split_key(seed, "test"), spec, starts)
    res = jax.jit(lambda c: jaxsmc.rollout(c, store=True))(S.apply(cfg, sc))
    dt = cfg.sim.dt
    t = np.asarray(res.traj.t).reshape(len(res.traj.t), -1)[:, 0]
    U = np.asarray(res.traj.U)  # (n, 4, B)
    z = np.asarray(res.traj.zeta1) if res.traj.zeta1 is not None else None  # (n, 6, B)
    valid = np.asarray(res.traj.valid)
    tv = np.abs(np.diff(U[:, 1, :], axis=0)) + np.abs(np.diff(U[:, 2, :], axis=0))
    w = round(WINDOW / dt)
    first = tv[:w].sum(0) / WINDOW
    last = tv[-w:].sum(0) / WINDOW
    out = {
        "preset": preset,
        "overrides": overrides,
        "T": T,
        "starts": starts,
        "failed": int((~valid[-1]).sum()),
        "t_fail": sorted(float(x) for x in np.asarray(res.metrics.t_div) if np.isfinite(x)),
        "chatter_first": first.tolist(),
        "chatter_last": last.tolist(),
        "chatter_ratio": (last / first).tolist(),
    }
    if z is not None:
        for at in sorted({a for a in (10.0, 20.0, 40.0) if a < T} | {T}):
            k = min(int(np.searchsorted(t, at - 0.5 * dt)), len(t) - 1)
            out[f"zeta1_max_at_{at:g}"] = z[k].max(0).tolist()
    return out


def main(argv=None):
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
    if a.json:
        print(json.dumps(r))
        return
    print(f"{a.preset} {' '.join(a.overrides)}: {a.starts} rest starts, {a.T:g} s")
    print(f"failed: {r['failed']} of {a.starts} (at {', '.join(f'{x:.2f}' for x in r['t_fail']) or '-'} s)")
    for key in [k for k in r if k.startswith("zeta1_max_at_")]:
        v = np.asarray(r[key])
        print(f"max zeta1 at {key[13:]:>3} s: median {np.median(v):8.3f}  max {v.max():8.3f}")
    ratio = np.asarray(r["chatter_ratio"])
    print(
        f"chattering U2+U3 first {WINDOW:g} s: median {np.median(r['chatter_first']):.4g} N m/s; "
        f"last {WINDOW:g} s / first: median {np.median(ratio):.3g}, max {ratio.max():.3g}"
    )


if __name__ == "__main__":
    main()
