"""Single closed-loop runs with their full trajectories: :func:`run_simulate` (one config),
:func:`run_compare` (the paper's three surfaces) and :func:`run_replay` (one scenario of an
evaluation again). Each writes its files into a directory and returns what it wrote, with the
metrics."""

from __future__ import annotations

from pathlib import Path

import jax

from ..batch import families
from ..batch import scenarios as S
from ..io import atomic_write, toml_dumps, write_json, write_npz
from ..sim.config import ConfigError
from . import experiment
from .batch_eval import read_manifest

TRAJECTORY = ("t", "x", "U", "e", "S", "zeta1", "valid", "r")
ROTORS = ("omega_cmd", "omega", "thrust", "saturated")
"""What a rotor actuator adds to ``trajectory.npz``: speed commands and speeds (rad/s), thrusts (N),
each ``(n, 4)``, and ``saturated`` ``(n,)``."""


def _write_run(res: dict, out: Path) -> list[Path]:
    """``trajectory.npz`` and ``metrics.json`` of one :func:`experiment.run` result (``S`` and
    ``zeta1`` only for a controller that has them; the reference ``r`` ``(n, 4 + ...)``: position,
    yaw and their derivatives; the rotors' :data:`ROTORS` for a rotor airframe)."""
    arrays = {k: res[k] for k in TRAJECTORY if res.get(k) is not None}
    arrays.update({k: res["actuator"][k] for k in ROTORS if k in res.get("actuator", {})})
    return [write_npz(out / "trajectory.npz", **arrays), write_json(out / "metrics.json", res["metrics"])]


def paper_figures(runs: dict, out: Path) -> list[Path]:
    """The paper's figures (a)-(g) of the runs (label -> result), against the first one's reference."""
    from .. import plots  # matplotlib loads when a figure is drawn, not with jaxsmc

    first = next(iter(runs.values()))
    return plots.figures(runs, {"t": first["t"], "r": first["r"]}, out)


def run_simulate(raw: dict, out: str | Path, figures: bool = True) -> dict:
    """Simulate the validated config ``raw``; writes ``trajectory.npz`` (t, x, U, e, S, zeta1,
    valid, the reference r and, on rotors, omega_cmd, omega, thrust, saturated), ``metrics.json``,
    ``config.toml`` (``raw``, usable as ``--config``) and, with
    ``figures``, the figures into ``out``. Returns ``label`` (the controller), ``metrics`` and
    ``paths``."""
    res = experiment.run(raw)
    out = Path(out)
    paths = [*_write_run(res, out), atomic_write(out / "config.toml", toml_dumps(raw))]
    label = experiment.controller_label(raw)
    if figures:
        paths += paper_figures({label: res}, out)
        paths += rotor_figure(res, raw, out)
    return {"label": label, "metrics": res["metrics"], "paths": paths}


def rotor_figure(res: dict, raw: dict, out: Path) -> list[Path]:
    """``fig_h_rotors.png`` of a rotor airframe's run (none for another actuator)."""
    if "omega" not in res.get("actuator", {}):
        return []
    from .. import plots

    act = raw["actuator"]
    return [plots.rotor_figure(res, act["w_min"], act["w_max"], out / "fig_h_rotors.png")]


def run_compare(raw: dict, out: str | Path, raws: dict | None = None) -> dict:
    """Run the three surfaces on ``raw`` (or each config of ``raws``, label -> validated config);
    writes ``table.csv``, ``table.md``, ``metrics.json`` (per controller), ``config.toml`` and the
    figures into ``out``. Returns ``metrics`` (label -> metrics) and ``paths``."""
    results = experiment.compare(raw) if raws is None else {k: experiment.run(r) for k, r in raws.items()}
    out = Path(out)
    paths = experiment.write_tables(results, out, raw["sim"]["T"])
    paths.append(write_json(out / "metrics.json", {k: v["metrics"] for k, v in results.items()}))
    paths.append(atomic_write(out / "config.toml", toml_dumps(raw)))
    paths += paper_figures(results, out)
    return {"metrics": {k: v["metrics"] for k, v in results.items()}, "paths": paths}


def run_replay(eval_dir: str | Path, scenario: int, out: str | Path | None = None) -> dict:
    """Re-run scenario ``scenario`` of the evaluation in ``eval_dir`` (its config, scenario set and
    precision) with the full trajectory; writes ``trajectory.npz``, ``metrics.json`` and the
    figures into ``out`` (default ``eval_dir/replay_<scenario>``). Returns ``metrics``, ``out``
    and ``paths``."""
    src = Path(eval_dir)
    man = read_manifest(src)
    if not 0 <= scenario < man["n"]:
        raise ConfigError(f"--scenario {scenario}: the evaluation has scenarios 0..{man['n'] - 1}")
    if man["dtype"] == "float64":
        jax.config.update("jax_enable_x64", True)
    sc = S.sample(
        S.split_key(man["seed"], man["split"]), families.validate_spec(man["spec"]), 1, start=scenario
    )
    res = experiment.run(man["config"], sc)
    out = Path(out) if out else src / f"replay_{scenario}"
    paths = _write_run(res, out) + paper_figures({f"scenario {scenario}": res}, out)
    paths += rotor_figure(res, man["config"], out)  # the nominal limits (an airframe draw moves them)
    return {"metrics": res["metrics"], "out": out, "paths": paths}
