"""Build the notebooks from their cell sources: ``python notebooks/_build.py`` writes them,
``python notebooks/_build.py --execute [NAME ...]`` also runs each (or the named ones) at full
size in a fresh kernel and keeps the outputs (needs nbclient and ipykernel, in the test extras). Cells are plain strings below so
diffs stay readable."""

import sys
from pathlib import Path

import nbformat

HERE = Path(__file__).parent

SETUP = """import os
SMALL = os.environ.get("JAXSMC_NOTEBOOK_SIZE") == "ci"   # CI runs a small version
import jax
from jaxsmc.batch.evaluate import configure_cpu_devices
try:
    configure_cpu_devices()          # one XLA CPU device per core (before JAX starts)
except RuntimeError:
    pass
import numpy as np, matplotlib.pyplot as plt
from IPython.display import Image, Markdown, display
import jaxsmc"""

NB = {
    "01_reproduce_paper": [
        (
            "md",
            """# 01 — Reproduce the paper

The three controllers of the paper (ASTITSMC, ASTLSMC, ASTTSMC) on the `paper` preset: the figures
(a)–(f) plus the inputs, and the comparison table. The paper's text is garbled in places; jaxsmc
fixes one reading (`docs/reading.md`). Two choices matter most here:

* **initial state** `(1, −1, 1, 0, 0, 0, 1, −1, 1, 0, 0, 0)` read literally in the order
  (x, ẋ, y, ẏ, z, ż, φ, φ̇, θ, θ̇, ψ, ψ̇): the vehicle starts tilted by 1 rad in roll and pitch;
* **command filter**: the paper does not say how φ̇d, φ̈d, θ̇d, θ̈d are obtained; jaxsmc uses a
  critically damped second-order filter with ωn = 200 rad/s.""",
        ),
        ("code", SETUP),
        (
            "code",
            """from jaxsmc import plots
from jaxsmc.workflows import experiment
T = 4.0 if SMALL else 20.0
raw = jaxsmc.load("paper", overrides=[f"sim.T={T}"])
results = experiment.compare(raw)
for name, r in results.items():
    m = r["metrics"]
    print(f"{name}: " + (f"diverged at t = {m['t_div']:.3f} s" if m["diverged"] else
          "position settles by " + ", ".join(f"{c} {m['errors'][c]['conv_time']}" for c in "xyz")))""",
        ),
        (
            "code",
            """out = "out/01"   # this notebook's figures (out/ is ignored by git)
first = next(iter(results.values()))
paths = plots.figures(results, {"t": first["t"], "r": first["r"]}, out)
for p in paths:
    display(Image(filename=str(p), width=560))""",
        ),
        (
            "code",
            """experiment.write_tables(results, out, T)
display(Markdown(open(f"{out}/table.md").read()))""",
        ),
        (
            "md",
            """## What the paper claims and what the simulation shows

The paper claims ASTITSMC converges fastest (position error ≈ 0 from about 0.6 s), ASTTSMC next
(≈ 1.2 s), ASTLSMC last (≈ 1.98 s). Under this reading ASTITSMC settles by about 0.71 s and ASTTSMC
by about 2.0 s, while ASTLSMC with the printed gains diverges at 0.259 s: the divergence is detected,
reported with its time, and its curves end there.""",
        ),
        (
            "code",
            """# the command filter bandwidth matters: much lower values destabilise the paper loop
for wn in (200.0, 50.0, 20.0):
    m = experiment.run(jaxsmc.load("paper", overrides=[f"sim.T={T}", f"controller.wn={wn}"]))["metrics"]
    print(f"wn = {wn:5.0f} rad/s: " + (f"diverged at {m['t_div']:.3f} s" if m["diverged"] else
          f"y RMSE {m['errors']['y']['rmse']:.4f} m"))""",
        ),
    ],
    "02_monte_carlo": [
        (
            "md",
            """# 02 — Monte Carlo over disturbance scenarios

Thousands of scenarios drawn from a PRNG key, evaluated in one sharded, chunked batch: the metrics
as distributions, the failure rate, a worst-case replay, and how the result changes with the size
of the disturbance.""",
        ),
        ("code", SETUP),
        (
            "code",
            """from jaxsmc import plots
from jaxsmc.batch import evaluate as E, families, scenarios as S, summary as SM
from jaxsmc.workflows import experiment
N = 64 if SMALL else 4096
T = 3.0 if SMALL else 20.0
raw = jaxsmc.load("paper", overrides=[f"sim.T={T}"])
cfg = jaxsmc.build(raw)
spec = families.load_spec("mixed")
print(spec)
scen, met = E.evaluate(cfg, spec, n=N, seed=0, split="test")
summ = SM.summarize(met, np.asarray(scen.index), np.asarray(scen.seed))
print(f"{summ['n']} scenarios on {len(jax.devices())} device(s), failure rate {summ['failure_rate']:.1%}")
display(Markdown(SM.to_markdown(summ).split("## Diverged")[0][:3000]))""",
        ),
        (
            "code",
            """cols = {**S.table(scen), **SM.columns(met)}
for p in plots.evaluation_figures(cols, summ, "out/02"):
    display(Image(filename=str(p), width=700))""",
        ),
        (
            "code",
            """# replay the worst scenario by its index: same parameters, full trajectory
worst = int(np.argmax(cols["rmse.position"]))
run = experiment.run(raw, S.sample(S.split_key(0, "test"), spec, 1, start=worst))
display(Image(filename=str(plots.replay_figure({f"#{worst}": run}, "out/02")), width=600))""",
        ),
        ("md", "## How the result changes with the disturbance size"),
        (
            "code",
            """rows = []
n = 32 if SMALL else 1024
for lo, hi in ((0.0, 2.0), (2.0, 5.0), (5.0, 10.0), (10.0, 20.0), (20.0, 40.0)):
    sp = families.validate_spec({"paper": {"amplitude": [lo, hi]}})
    sc, m = E.evaluate(cfg, sp, n=n, seed=1, split="test")
    s = SM.summarize(m, np.asarray(sc.index), np.asarray(sc.seed))
    rows.append((f"{lo}-{hi}", s["failure_rate"], s["metrics"]["rmse.position"]["p50"], s["metrics"]["rmse.position"]["p95"]))
for r in rows:
    print("amplitude %-8s failure %5.1f%%  position RMSE p50 %s  p95 %s" % (r[0], 100 * r[1], r[2], r[3]))""",
        ),
    ],
    "03_tune_gains": [
        (
            "md",
            """# 03 — Tune the gains with an optax loop

Every piece written out: the loss (paper-normalised tracking + chattering through the closed loop,
with straight-through surrogate gradients), the gradient, the update. Then the held-out comparison
with the exact controller, and the tracking-versus-chattering trade-off.""",
        ),
        ("code", SETUP),
        (
            "code",
            """import dataclasses, jax.numpy as jnp, optax
from jaxsmc.batch import scenarios as S
from jaxsmc.batch import families
from jaxsmc.tuner import reparam as R
from jaxsmc.control import surrogates
from jaxsmc.tuner import tuning as TU
from jaxsmc.sim.adjoint import Checkpointed
T_train = 1.0 if SMALL else 3.0
raw = jaxsmc.load("paper", overrides=[f"sim.T={T_train}"])
cfg = jaxsmc.build(raw)
params = R.make_params(["lam1", "lam2", "eps", "tau"])
u0 = R.initial_u(cfg, params)
spec = families.load_spec("mixed")
train = S.sample(S.split_key(0, "train"), spec, 16)
ste = dataclasses.replace(cfg, ops=surrogates.make("ste"))

def metrics(c, sc):
    return jaxsmc.rollout(S.apply(c, sc), store=False, adjoint=Checkpointed()).metrics

m0 = metrics(cfg, train)          # exact controller, paper gains: the normalisers
P0 = jnp.mean(jnp.sum(m0.ise[:3], 0)); C0 = jnp.mean(jnp.sum(m0.tv_rate, 0))

def loss(u, w_chatter=0.3):
    m = metrics(R.apply(ste, params, u), train)
    tracking = jnp.mean(jnp.sum(m.ise[:3], 0)) / P0
    chatter = jnp.mean(jnp.sum(m.tv_rate, 0)) / C0
    return tracking + w_chatter * chatter, (tracking, chatter)

value_and_grad = jax.jit(jax.value_and_grad(loss, has_aux=True))""",
        ),
        (
            "code",
            """opt = optax.chain(optax.clip_by_global_norm(1.0), optax.adam(0.1))
u, state = u0, opt.init(u0)
hist = []
for step in range(3 if SMALL else 40):
    (val, (tr, ch)), g = value_and_grad(u)
    updates, state = opt.update(g, state, u)
    u = optax.apply_updates(u, updates)
    hist.append((float(val), float(tr), float(ch)))
    if step % 5 == 0:
        print(f"step {step:2d} loss {float(val):.4f} tracking {float(tr):.3f} chattering {float(ch):.3f}")
plt.plot(np.array(hist)); plt.legend(["loss", "tracking", "chattering"]); plt.xlabel("step"); plt.show()
print({k: np.round(np.asarray(v), 2) for k, v in R.values(u, params).items()})""",
        ),
        (
            "md",
            """This bare loop has none of `jaxsmc tune`'s guards (soft-capped cost terms, validation with
the exact controller, best-on-validation gains, rollback): a step can land on gains under which a
training scenario diverges, and the loss spikes by orders of magnitude before the next steps
recover. Clipping the gradient's norm keeps that step from throwing the gains far.""",
        ),
        ("md", "## Held-out comparison with the exact controller"),
        (
            "code",
            """from jaxsmc.batch import evaluate as E
T_test = 3.0 if SMALL else 20.0
cfg_t = jaxsmc.build(jaxsmc.load("paper", overrides=[f"sim.T={T_test}"]))
test = S.sample(S.split_key(0, "test"), spec, 32 if SMALL else 256)
run = E.make_evaluator(cfg_t, test, jax.devices()[:1])
rows = {}
for name, uu in (("paper", u0), ("tuned", u)):
    m = run(R.apply(cfg_t, params, uu), test)
    rows[name] = (np.mean(np.sum(m.ise[:3], 0)), np.mean(np.sum(m.tv_rate, 0)), np.mean(m.diverged))
for name, (tr, ch, f) in rows.items():
    print(f"{name:6s} tracking {tr / rows['paper'][0]:.3f}  chattering {ch / rows['paper'][1]:.3f}  failures {f:.1%}")""",
        ),
        ("md", "## The trade-off: sweep the chattering weight"),
        (
            "code",
            """pts = []
for w in ((0.0, 3.0) if SMALL else (0.0, 0.3, 1.0, 3.0)):
    vg = jax.jit(jax.value_and_grad(lambda uu: loss(uu, w), has_aux=True))
    uu, st = u0, opt.init(u0)
    for _ in range(2 if SMALL else 25):
        (_, aux), g = vg(uu)
        upd, st = opt.update(g, st, uu)
        uu = optax.apply_updates(uu, upd)
    m = run(R.apply(cfg_t, params, uu), test)
    pts.append((w, np.mean(np.sum(m.ise[:3], 0)) / rows["paper"][0], np.mean(np.sum(m.tv_rate, 0)) / rows["paper"][1]))
p = np.array(pts)
plt.plot(p[:, 2], p[:, 1], "o-"); plt.plot([1], [1], "k*", label="paper")
for w, tr, ch in pts: plt.annotate(f"w={w:g}", (ch, tr))
plt.xlabel("chattering (paper = 1)"); plt.ylabel("tracking (paper = 1)"); plt.legend(); plt.show()""",
        ),
    ],
    "04_new_controller": [
        (
            "md",
            """# 04 — Add a sliding surface of your own, as a plug-in

A surface is one small class in a file of your own: `GAINS` declares its gains (schema, tuning
bounds, default), `init` gives its memory at t = 0 and `__call__` returns the sliding variable S,
the correction of the equivalent control (so that Ṡ = 0 on the nominal model) and the derivative
of its memory. One call, `jaxsmc.registry.register_surface`, makes it a surface like the built-in
ones: in the config schema, in `simulate`, `evaluate` and `tune` (`--plugin FILE.py` on the command
line). Nothing inside the package changes.

Here a **fast terminal surface** with a gain of its own, α:

S = ė + α e + β sig(e)^λ,  a_eq correction = −(α + β λ max(|e|, e_floor)^(λ−1)) ė

(the terminal surface's β, λ and e_floor plus the new α).""",
        ),
        ("code", SETUP),
        (
            "code",
            """import os, shutil
shutil.rmtree("out/04", ignore_errors=True)  # this notebook's outputs, fresh on every run
os.makedirs("out/04")""",
        ),
        (
            "code",
            """%%writefile out/04/fast_tsmc.py
from jaxsmc import registry
from jaxsmc._schema import pos
from jaxsmc.contracts import Surface
from jaxsmc.control.gains import GainSpec
from jaxsmc.control.surfaces import TSMC


class FastTSMC(Surface):
    name = "fast_tsmc"
    GAINS = {"alpha": GainSpec(pos(6), bounds=(0.1, 100.0), default=1.0,
                               doc="alpha, the linear part of the fast terminal surface")}

    def init(self, e, de, gains):
        return ()

    def __call__(self, e, de, state, gains, ops):
        S, corr, _ = TSMC()(e, de, state, gains, ops)
        return S + gains.alpha * e, corr - gains.alpha * de, ()


registry.register_surface(FastTSMC(), replace=True)""",
        ),
        (
            "code",
            """from jaxsmc import registry, plots
registry.load_plugin_file("out/04/fast_tsmc.py")
T = 4.0 if SMALL else 20.0
runs = {}
for surface in ("itsmc", "tsmc", "fast_tsmc"):
    raw = jaxsmc.load("paper", surface=surface, overrides=[f"sim.T={T}"])   # alpha: its default, 1
    res = jaxsmc.simulate(jaxsmc.build(raw))
    tr = jax.tree.map(np.asarray, res.traj)
    runs[surface] = dict(t=tr.t, x=tr.x, U=tr.U, e=tr.e, zeta1=tr.zeta1, valid=tr.valid,
                         t_div=float(res.metrics.t_div) if bool(res.metrics.diverged) else None)
    m = res.metrics
    print(f"{surface:10s} diverged={bool(m.diverged)}  position RMSE {np.round(np.asarray(m.rmse[:3]), 4)}  "
          f"chattering U2,U3 {np.round(np.asarray(m.tv_rate[1:3]), 1)}")
print("the new gain in the validated config:", raw["gains"]["alpha"])""",
        ),
        (
            "md",
            """A much larger α in the position loop destabilises the cascade with the paper's attitude
gains: the run below diverges, and jaxsmc reports it (with its time) instead of printing NaN.""",
        ),
        (
            "code",
            """raw = jaxsmc.load("paper", surface="fast_tsmc", overrides=[f"sim.T={T}", "gains.alpha=[40,40,40,1,1,1]"])
m = jaxsmc.simulate(jaxsmc.build(raw)).metrics
print("alpha = 40:", f"diverged at t = {float(m.t_div):.3f} s" if bool(m.diverged) else "no divergence")""",
        ),
        (
            "code",
            """ref = {"t": runs["itsmc"]["t"], "r": np.stack([np.cos(runs["itsmc"]["t"]), np.sin(runs["itsmc"]["t"]),
        0.5 * runs["itsmc"]["t"], 0 * runs["itsmc"]["t"]], 1)}
for p in plots.figures(runs, ref, "out/04")[1:2]:
    display(Image(filename=str(p), width=600))""",
        ),
        (
            "md",
            """The same file on the command line: batch evaluation over disturbance scenarios, and tuning
of the new gain α together with β and ε (a short run at CI size).""",
        ),
        (
            "code",
            """from jaxsmc.cli import main
n = 64 if SMALL else 1024
rc = main(["evaluate", "--plugin", "out/04/fast_tsmc.py", "--surface", "fast_tsmc", "--scenarios", str(n),
           "--family", "mixed", "--set", f"sim.T={T}", "--replays", "0", "--out", "out/04/eval"])
assert rc == 0
print(open("out/04/eval/summary.md").read()[:1200])""",
        ),
        (
            "code",
            '''import tomllib
small = dict(batch=4, val=4, test=8, steps=4, every=2, T_train=0.3, T_eval=1.0, t_c=0.05)
full = dict(batch=32, val=64, test=256, steps=60, every=10, T_train=2.0, T_eval=20.0, t_c=1.0)
c = small if SMALL else full
with open("out/04/tune.toml", "w") as f:
    f.write(f"""[base]
preset = "paper"
surface = "fast_tsmc"
[tune]
params = ["alpha", "beta", "eps"]
[scenarios]
batch = {c['batch']}
val = {c['val']}
test = {c['test']}
[optim]
steps = {c['steps']}
val_every = {c['every']}
checkpoint_every = {c['every']}
horizons = [[0, {c['T_train']}]]
warmup = 1
[eval]
T = {c['T_eval']}
[cost]
chatter_from = {c['t_c']}
[baseline]
method = "none"
""")
rc = main(["tune", "--plugin", "out/04/fast_tsmc.py", "--config", "out/04/tune.toml", "--out", "out/04/tune"])
assert rc == 0
print(tomllib.load(open("out/04/tune/gains.toml", "rb"))["gains"])''',
        ),
    ],
    "05_robustness": [
        (
            "md",
            """# 05 — Robustness: the worst case inside the bounds, and robust tuning

Sliding-mode control is chosen for robustness to bounded matched disturbances (the paper's
Assumption 2). Random scenarios say little about the worst case inside those bounds; the simulator
is differentiable and batched, so it can search the bounded set by gradient ascent from many
starts at once. This notebook attacks the paper gains in a set of per-channel sinusoids and ramp
steps with |d| ≤ D and |ḋ| ≤ D′ (`jaxsmc.robust.sets`), compares the projected gradient attack
with random search and CMA-ES at the same rollout budget, replays an exported worst case, and
fine-tunes the nominal gains against attacked scenarios (min-max: by the gradient, and by
CMA-ES with the exact chattering as a constraint).

Sizes: `JAXSMC_NOTEBOOK_SIZE=ci` is the tests' (every cell at toy sizes), unset the default (under
five minutes on 2 cores, mostly compilation; the gradient min-max fine-tuning is left out), `full`
the documented runs' (not timed here).""",
        ),
        ("code", SETUP),
        (
            "code",
            """import shutil
from pathlib import Path
from jaxsmc.robust import sets as Z
from jaxsmc.workflows import run_attack, run_replay_scenario

FULL = os.environ.get("JAXSMC_NOTEBOOK_SIZE") == "full"   # the sizes of the documented runs
size = lambda ci, default, full: ci if SMALL else (full if FULL else default)  # noqa: E731
T = size(0.3, 2.0, 5.0)
# start at rest on the helix: the ITAE then measures what the disturbance does, not the paper's
# initial transient (its x0 has a 1 rad tilt)
raw = jaxsmc.load("paper", overrides=[f"sim.T={T}", "sim.x0=[1,0,0,1,0,0.5,0,0,0,0,0,0]"])
dset = Z.DisturbanceSet(K=3, J=1, D=(1.0,) * 6, D_rate=(3.0,) * 6, mass=(0.0, 0.0), inertia=(0.0, 0.0),
                        drag=(0.0, 0.0), position=(0.0, 0.0), velocity=(0.0, 0.0), angle=(0.0, 0.0),
                        rate=(0.0, 0.0), step_time=(0.1, 0.25) if SMALL else (0.5, 4.5))
print(dset.dim(), "coordinates per scenario; ramp rise time", round(dset.tau, 3), "s")
starts, budget = size((8, 16), (64, 192), (256, 2048))
shutil.rmtree("out/05", ignore_errors=True)  # a fresh run: an attack never overwrites one
res = run_attack(raw, "out/05/attack", dset=dset, cost="itae", budget=budget, starts=starts,
                 popsize=4 if SMALL else 0, log=print)
display(Markdown(res["table"]))""",
        ),
        (
            "code",
            """for f in ("fig_cost_vs_budget.png", "fig_worst_trajectories.png"):
    display(Image(filename=f"out/05/attack/{f}", width=640))""",
        ),
        (
            "md",
            """Every worst scenario is a self-contained TOML file (each channel's sinusoids as amplitude,
angular frequency and phase, the ramps as time and size, the config and gains): `jaxsmc replay
FILE.toml` or any other simulator can run it again.""",
        ),
        (
            "code",
            """f = Path("out/05/attack/worst/gradient_00.toml")
print("\\n".join(f.read_text().splitlines()[:24]))
rep = run_replay_scenario(f, figures=False)
print(f"replayed {rep['cost']} {rep['value']:.8g}, reported {rep['reported']:.8g}")""",
        ),
        (
            "md",
            """## Robust tuning: min-max fine-tuning from the nominal gains

The nominal tuning first; then a min-max loss (half the minibatch, half a pool of attacked
scenarios) continues from its gains, and keeps the checkpoint of the lowest worst case of a
validation attack among those that chatter at most 0.95 of the paper gains and cost at most
1.1 times the start on validation (`robust.select = "attack"`). The same min-max searched by
CMA-ES (`robust.method = "cmaes"`, `jaxsmc.tuner.robust_es`): exact rollouts only, the pool's
worst ITAE minimised with the training scenarios' exact chattering and cost as penalised
constraints, the same selection.""",
        ),
        (
            "code",
            """import copy
from jaxsmc.tuner.config import default_config, validate
from jaxsmc.tuner.loop import train
from jaxsmc.tuner.robust_es import cmaes_minmax
from jaxsmc.tuner.run import Run
from jaxsmc.robust import attack as A
from jaxsmc.tuner import reparam as R
from jaxsmc.workflows.attack_job import nominal_scale

base = default_config().to_dict()   # TOML tables, changed below and validated
base["optim"].update(steps=size(2, 4, 30), val_every=size(2, 3, 5), horizons=[[0, 0.2 if SMALL else 2.0]], warmup=1)
base["scenarios"].update(batch=size(4, 8, 16), val=size(4, 8, 32), test=size(4, 16, 64))
base["eval"] = {"T": T}
base["cost"]["chatter_from"] = 0.05 if SMALL else 1.0
base["baseline"]["method"] = "none"
run = Run(validate(base), jax.devices(), log=lambda s: None)
results = {"none": train(run, Path("out/05/tune_none"))["u"]}

fine = copy.deepcopy(base)
fine["optim"].update(lr=0.015, val_every=2)
fine["cost"]["chatter_cap"] = 0.95
fine["robust"] = {"mode": "minmax", "pool": size(2, 4, 32), "every": 3, "attack_steps": 1 if SMALL else 2,
                  "weight": 0.5, "attack_cost": "itae", "select": "attack",
                  "val_starts": size(2, 8, 64), "val_iters": size(1, 1, 4)}
if size(True, False, True):  # its compilations alone take minutes: not at the default size
    run_fine = Run(validate(fine), jax.devices(), log=lambda s: None)
    results["minmax-fine"] = train(run_fine, Path("out/05/tune_minmax_fine"), u_start=results["none"])["u"]
else:
    print("the gradient min-max fine-tuning runs with JAXSMC_NOTEBOOK_SIZE=full (and in the tests)")

es = copy.deepcopy(fine)
es["optim"]["steps"] = size(2, 3, 30)   # generations
es["scenarios"]["batch"] = size(4, 8, 64)
es["robust"].update(method="cmaes", pool=size(2, 8, 64), attack_starts=size(2, 8, 128),
                    attack_steps=1 if SMALL else 4, sigma0=0.2)
run_es = Run(validate(es), jax.devices(), log=lambda s: None)
results["minmax-cmaes"] = cmaes_minmax(run_es, Path("out/05/tune_minmax_cmaes"), u_start=results["none"])["u"]""",
        ),
        (
            "code",
            """n, Te = run.tc.scenarios.test, run.tc.eval.T
cfg_e = run.cfg(Te)
ctx = A.Context(cfg_e, dset, "itae", nominal_scale(cfg_e), run.devices, size(8, 16, 128))
rows = []
names = {"none": "nominal-tuned", "minmax-fine": "min-max fine-tuned", "minmax-cmaes": "CMA-ES min-max"}
for name, u in {"paper": run.u0, **{names[k]: u for k, u in results.items()}}.items():
    ho = run.cost_of(u, "test", n, Te)
    ctx.cfg = R.apply(cfg_e, run.params, u)
    worst, _ = A.gradient_attack(ctx, 2 * ctx.starts, seed=7, keep=1)
    rows.append(f"| {name} | {ho['tracking']:.3f} | {ho['chatter']:.3f} | {worst.values[0]:.5g} |")
display(Markdown("| gains | held-out tracking | held-out chattering | fresh-attack worst ITAE |\\n|---|---|---|---|\\n" + "\\n".join(rows)))""",
        ),
        (
            "md",
            """What the full-size runs measured (`tuning/robust_compare.py`, `tuning/baselines_compare.py`) is
in `docs/robustness.md`.""",
        ),
    ],
}


def build(execute: bool = False, only: tuple = ()):
    for name, cells in NB.items():
        if only and name not in only:
            continue
        nb = nbformat.v4.new_notebook()
        nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
        nb.cells = [
            nbformat.v4.new_markdown_cell(src) if kind == "md" else nbformat.v4.new_code_cell(src)
            for kind, src in cells
        ]
        if execute:  # in a scratch directory, so the files a notebook writes stay out of the repo
            import tempfile

            import nbclient

            print(f"executing {name} ...", flush=True)
            with tempfile.TemporaryDirectory() as tmp:
                nbclient.NotebookClient(
                    nb, timeout=1800, kernel_name="python3", resources={"metadata": {"path": tmp}}
                ).execute()
        nbformat.write(nb, HERE / f"{name}.ipynb")


if __name__ == "__main__":
    args = sys.argv[1:]
    build(execute="--execute" in args, only=tuple(a for a in args if not a.startswith("-")))
