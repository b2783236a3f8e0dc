"""Figures of the paper's comparison (a)–(f) plus the control inputs, as PNG files.

Every function takes ``runs``: a mapping from a label to a dict with numpy arrays ``t, x, U, e,
zeta1, valid`` (a rollout's trajectory) and ``t_div`` (``None`` if it did not diverge). A diverged
run is drawn up to its divergence and marked there.
"""

from __future__ import annotations

import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .io import atomic_write  # noqa: E402

ERR_LABELS = [
    "$e_x$ (m)",
    "$e_y$ (m)",
    "$e_z$ (m)",
    r"$e_\phi$ (rad)",
    r"$e_\theta$ (rad)",
    r"$e_\psi$ (rad)",
]
IN_LABELS = ["$U_1$ (N)", "$U_2$ (N m)", "$U_3$ (N m)", "$U_4$ (N m)"]


def _valid(run):
    return np.asarray(run["valid"], bool)


def _save(fig, path: Path) -> Path:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return atomic_write(path, buf.getvalue())


def _mark(ax, run):
    if run.get("t_div") is not None:
        ax.axvline(run["t_div"], color="k", ls=":", lw=0.8)
        ax.annotate(
            f"diverged {run['t_div']:.3f} s",
            (run["t_div"], ax.get_ylim()[1]),
            fontsize=7,
            ha="left",
            va="top",
            rotation=90,
        )


def _limit(ax, runs, key, i, ref_values):
    """Scale the axis to the runs that did not diverge, so a diverging run does not flatten them."""
    kept = [run[key][_valid(run)][:, i] for run in runs.values() if run.get("t_div") is None]
    if ref_values is not None:
        kept.append(ref_values)
    if not kept or len(kept) == len(runs) + (ref_values is not None):
        return
    lo, hi = min(float(np.min(k)) for k in kept), max(float(np.max(k)) for k in kept)
    pad = 0.15 * (hi - lo) + 1e-9
    ax.set_ylim(lo - pad, hi + pad)


def _series(axes, runs, key, idx, labels, title, ref=None, alpha=1.0):
    for j, ax in enumerate(axes):
        if ref is not None:
            ax.plot(ref["t"], ref["r"][:, j], "k--", lw=1, label="reference")
        for k, (name, run) in enumerate(runs.items()):
            v = _valid(run)
            # later runs thinner, so that an earlier one's band shows through
            ax.plot(run["t"][v], run[key][v][:, idx[j]], lw=0.9 / (1 + 0.35 * k), alpha=alpha, label=name)
        _limit(ax, runs, key, idx[j], ref["r"][:, j] if ref is not None else None)
        for run in runs.values():
            _mark(ax, run)
        ax.set_ylabel(labels[j])
        ax.grid(alpha=0.3)
    axes[0].set_title(title)
    axes[0].legend(fontsize=7, loc="upper right")
    axes[-1].set_xlabel("t (s)")


def figures(runs: dict, ref: dict, outdir: str | Path) -> list[Path]:
    """Write fig_a_3d.png … fig_g_inputs.png into ``outdir``; ``ref`` holds ``t`` and ``r (n,4)``.
    The adaptive-gain figures (e), (f) show the runs whose controller has adaptive gains (a
    ``zeta1`` that is not None) and are left out when none has."""
    outdir = Path(outdir)
    paths = []

    fig = plt.figure(figsize=(6, 5))
    ax = fig.add_subplot(projection="3d")
    ax.plot(ref["r"][:, 0], ref["r"][:, 1], ref["r"][:, 2], "k--", lw=1, label="reference")
    for name, run in runs.items():
        v = _valid(run)
        x = run["x"][v]
        ax.plot(x[:, 0], x[:, 2], x[:, 4], lw=0.9, label=name)
        if run.get("t_div") is not None:
            ax.scatter(x[-1, 0], x[-1, 2], x[-1, 4], marker="x", color="k")
    ax.set_xlabel("x (m)"), ax.set_ylabel("y (m)"), ax.set_zlabel("z (m)")
    ax.set_title("(a) 3-D trajectory")
    ax.legend(fontsize=7)
    paths.append(_save(fig, outdir / "fig_a_3d.png"))

    for tag, sl, title in (
        ("b_position_errors", slice(0, 3), "(b) position errors"),
        ("c_attitude_errors", slice(3, 6), "(c) attitude errors"),
    ):
        fig, axes = plt.subplots(3, 1, figsize=(7, 6), sharex=True)
        _series(axes, runs, "e", list(range(6))[sl], ERR_LABELS[sl], title)
        paths.append(_save(fig, outdir / f"fig_{tag}.png"))

    fig, axes = plt.subplots(4, 1, figsize=(7, 8), sharex=True)
    _series(
        axes,
        runs,
        "x",
        [0, 2, 4, 10],
        ["x (m)", "y (m)", "z (m)", r"$\psi$ (rad)"],
        "(d) tracking of x, y, z, ψ",
        ref=ref,
    )
    paths.append(_save(fig, outdir / "fig_d_tracking.png"))

    adaptive = {k: r for k, r in runs.items() if r.get("zeta1") is not None}
    for tag, sl, title in (
        ("e_gains_position", slice(0, 3), "(e) adaptive gain ζ1, position loop"),
        ("f_gains_attitude", slice(3, 6), "(f) adaptive gain ζ1, attitude loop"),
    ):
        if not adaptive:
            break
        fig, axes = plt.subplots(3, 1, figsize=(7, 6), sharex=True)
        names = ["x", "y", "z", "φ", "θ", "ψ"][sl]
        _series(axes, adaptive, "zeta1", list(range(6))[sl], [f"ζ1 {n}" for n in names], title)
        paths.append(_save(fig, outdir / f"fig_{tag}.png"))

    fig, axes = plt.subplots(4, 1, figsize=(7, 8), sharex=True)
    _series(axes, runs, "U", [0, 1, 2, 3], IN_LABELS, "(g) control inputs", alpha=0.75)
    for j, ax in enumerate(axes):  # the axis fits the flight, not the start-up spike
        _robust_limit(ax, runs, "U", j)
    paths.append(_save(fig, outdir / "fig_g_inputs.png"))
    return paths


def _robust_limit(ax, runs, key, i, skip: float = 0.5, q: float = 0.5):
    """y-limits from the ``q``..``100 - q`` percentiles of the valid samples after ``skip``
    seconds of every run (a start-up spike then leaves the axis to the flight), padded."""
    kept = []
    for run in runs.values():
        t, v = np.asarray(run["t"]), _valid(run)
        sel = v & (t >= min(skip, 0.1 * float(t[-1])))
        if sel.any():
            kept.append(np.asarray(run[key])[sel][:, i])
    if not kept:
        return
    allv = np.concatenate(kept)
    lo, hi = np.percentile(allv, q), np.percentile(allv, 100 - q)
    pad = 0.25 * (hi - lo) + 1e-12 * max(1.0, abs(hi))
    ax.set_ylim(lo - pad, hi + pad)


def rotor_figure(run: dict, w_min: float, w_max: float, path: str | Path) -> Path:
    """A rotor airframe's rotors over one run: speeds (rad/s) against their limits, thrusts (N), with
    the samples where the allocation had to change the command (``saturated``) shaded."""
    t, act, ok = np.asarray(run["t"]), run["actuator"], _valid(run)
    t = t[ok]
    fig, (ax_w, ax_T) = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    for i in range(4):
        ax_w.plot(t, np.asarray(act["omega"])[ok, i], lw=0.9, label=f"rotor {i + 1}")
        ax_T.plot(t, np.asarray(act["thrust"])[ok, i], lw=0.9)
    for v in (w_min, w_max):
        ax_w.axhline(v, color="k", ls="--", lw=0.8)
    sat = np.asarray(act["saturated"], bool)[ok]
    for ax in (ax_w, ax_T):
        ax.fill_between(
            t, 0, 1, where=sat, color="tab:red", alpha=0.15, lw=0, transform=ax.get_xaxis_transform()
        )
        ax.grid(alpha=0.3)
        _mark(ax, run)
    ax_w.set_ylabel(r"$\omega_i$ (rad/s)")
    ax_T.set_ylabel("$T_i$ (N)")
    ax_T.set_xlabel("t (s)")
    ax_w.set_title(f"rotors: speeds within [{w_min:g}, {w_max:g}] rad/s (dashed); saturated samples shaded")
    ax_w.legend(fontsize=7, ncol=4, loc="upper right")
    return _save(fig, Path(path))


def evaluation_figures(
    cols: dict,
    summary: dict,
    outdir: str | Path,
    metrics=("rmse.position", "rmse.attitude", "conv_time.y", "tv_rate.U1", "tv_rate.U2", "effort.U1"),
) -> list[Path]:
    """ECDFs of key per-scenario metrics (non-diverged scenarios) and the failure rate."""
    outdir = Path(outdir)
    ok = ~np.asarray(cols["diverged"], bool)
    fig, axes = plt.subplots(2, 3, figsize=(11, 6))
    for ax, name in zip(axes.ravel(), metrics):
        v = np.asarray(cols[name], float)[ok]
        if name.startswith("conv_time."):
            v = v[np.asarray(cols["converged." + name.split(".", 1)[1]], bool)[ok]]
        v = np.sort(v[np.isfinite(v)])
        if v.size:
            ax.step(v, np.arange(1, v.size + 1) / v.size, where="post")
            st = summary["metrics"][name]
            for q, ls in (("p50", "--"), ("p95", ":")):
                ax.axvline(st[q], color="k", ls=ls, lw=0.8, label=f"{q} {st[q]:.3g}")
            ax.legend(fontsize=7)
        ax.set_title(name, fontsize=9)
        ax.set_ylabel("ECDF")
        if v.size and v[0] > 0 and v[-1] > 100 * v[0]:  # a long tail: log scale
            ax.set_xscale("log")
        else:
            ax.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(4))  # ticks that do not overlap
        ax.tick_params(labelsize=8)
        ax.grid(alpha=0.3)
    fig.suptitle(f"{summary['n']} scenarios, failure rate {summary['failure_rate']:.1%}")
    fig.tight_layout()
    paths = [_save(fig, outdir / "fig_ecdf.png")]

    fig, ax = plt.subplots(figsize=(4, 3))
    nd, n = summary["n_diverged"], summary["n"]
    ax.bar(["converged or bounded", "diverged"], [n - nd, nd], color=["tab:green", "tab:red"])
    ax.set_title(f"failure rate {summary['failure_rate']:.2%}")
    paths.append(_save(fig, outdir / "fig_failures.png"))
    return paths


def compare_rmse_figure(cols_of: dict, outdir: str | Path) -> Path:
    """ECDFs of the position RMSE and of the U2 + U3 chattering of several controllers on the same
    scenarios (``cols_of``: label -> per-scenario columns), failures in the legend."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for label, cols in cols_of.items():
        ok = ~np.asarray(cols["diverged"], bool)
        rmse = np.sqrt(sum(np.asarray(cols[f"rmse.{c}"], float) ** 2 for c in "xyz"))[ok]
        chat = (np.asarray(cols["tv_rate.U2"], float) + np.asarray(cols["tv_rate.U3"], float))[ok]
        name = f"{label} ({(~ok).sum()}/{ok.size} failed)"
        for ax, v in zip(axes, (rmse, chat)):
            v = np.sort(v[np.isfinite(v)])
            if v.size:
                ax.step(v, np.arange(1, v.size + 1) / v.size, where="post", label=name)
    for ax, title in zip(axes, ("position RMSE (m)", "chattering U2 + U3 (N m/s)")):
        ax.set_xlabel(title)
        ax.set_ylabel("ECDF")
        ax.set_xscale("log")
        ax.grid(alpha=0.3, which="both")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    return _save(fig, Path(outdir) / "fig_compare_rmse.png")


def replay_figure(replays: dict, outdir: str | Path, name: str = "fig_worst_replays.png") -> Path:
    """Position errors and inputs of re-simulated scenarios (label -> run dict as in :func:`figures`)."""
    fig, axes = plt.subplots(5, 1, figsize=(8, 10), sharex=True)
    for label, run in replays.items():
        v = _valid(run)
        for j in range(3):
            axes[j].plot(run["t"][v], run["e"][v][:, j], lw=0.8, label=label)
        axes[3].plot(run["t"][v], run["U"][v][:, 1], lw=0.6, label=label)
        axes[4].plot(run["t"][v], run["U"][v][:, 2], lw=0.6, label=label)
        for ax in axes:
            _mark(ax, run)
    for ax, lab in zip(axes, ERR_LABELS[:3] + IN_LABELS[1:3]):
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
    axes[0].set_title("worst scenarios, re-simulated")
    axes[0].legend(fontsize=7)
    axes[-1].set_xlabel("t (s)")
    return _save(fig, Path(outdir) / name)


def _marks(ax, selected, switches):
    for s in switches:
        ax.axvline(s, color="tab:gray", ls=":", lw=0.9)
    if selected is not None:
        ax.axvline(selected, color="tab:red", ls="--", lw=1.0)


def tuning_figures(
    history: list[dict],
    gains_hist: dict,
    paper: dict,
    outdir: str | Path,
    selected: int | None = None,
    switches: tuple = (),
) -> list[Path]:
    """Loss curves (training terms and validation) and the tuned gains relative to their start
    (on a log scale where they move by more than 3x), with the ``selected`` step (red dashes) and
    the steps where the training horizon changes (``switches``, grey dots) marked."""
    outdir = Path(outdir)
    steps = np.array([h["step"] for h in history])
    fig, ax = plt.subplots(figsize=(7, 4))
    for k in ("loss", "tracking", "chatter"):
        ax.plot(steps, [h[k] for h in history], label=f"train {k}")
    vs = [(h["step"], h["val_total"], h["val_tracking"]) for h in history if h["val_total"] is not None]
    if vs:
        v = np.array(vs)
        ax.plot(v[:, 0], v[:, 1], "ko-", label="val total (exact)")
        ax.plot(v[:, 0], v[:, 2], "ks--", label="val tracking (exact)")
    ax.axhline(1.0, color="gray", lw=0.8)
    _marks(ax, selected, switches)
    ax.set_xlabel("step"), ax.set_ylabel("cost (start = 1)")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    sel = "" if selected is None else f"; selected: step {selected} (red)"
    ax.set_title(f"tuning loss{sel}" + ("; horizon switches dotted" if switches else ""))
    paths = [_save(fig, outdir / "fig_loss.png")]
    fig, axes = plt.subplots(
        len(gains_hist), 1, figsize=(7, 1.8 * len(gains_hist)), sharex=True, squeeze=False
    )
    names = ["x", "y", "z", "φ", "θ", "ψ"]
    for ax, (k, v) in zip(axes[:, 0], gains_hist.items()):
        v = np.asarray(v).reshape(len(steps), -1)
        p0 = np.asarray(paper[k]).reshape(-1)
        ratio = v / p0
        for j in range(v.shape[1]):
            ax.plot(steps, ratio[:, j], lw=0.9, label=names[j] if v.shape[1] == 6 else k)
        pos = ratio[np.isfinite(ratio) & (ratio > 0)]
        if pos.size and pos.max() / pos.min() > 3:  # gains that move by factors: log scale, plain labels
            ax.set_yscale("log")
            ax.yaxis.set_major_formatter(matplotlib.ticker.FormatStrFormatter("%g"))
            ax.yaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        _marks(ax, selected, switches)
        ax.set_ylabel(f"{k} / start")
        ax.grid(alpha=0.3, which="both")
    axes[0, 0].legend(fontsize=7, ncol=6)
    axes[-1, 0].set_xlabel("step")
    paths.append(_save(fig, outdir / "fig_gains.png"))
    return paths
