"""The starting file of a new airframe (``jaxsmc airframe init``): ``extends`` its base and sets
the plant and rotor values with their units, and start gains scaled to its motors
(:mod:`.start`). Written only when it loads: an airframe that cannot hover, or a value out of its
range, is refused before anything is written."""

from __future__ import annotations

import datetime
import os
import tomllib
from pathlib import Path

from .._schema import ConfigError
from ..io import atomic_write
from ..sim.config import load
from ..sim.gains_file import packaged_controller_file
from . import drone_models as DM
from .start import start_gains, start_pid_gains

UNITS = {
    "g": "m/s^2, gravity",
    "m": "kg, take-off mass",
    "Jx": "kg m^2, inertia about the body x axis",
    "Jy": "kg m^2, about y",
    "Jz": "kg m^2, about z",
    "Jxy": "kg m^2, products of inertia (rigid body only)",
    "Jxz": "kg m^2",
    "Jyz": "kg m^2",
    "Jr": "kg m^2, propeller (rotor) inertia",
    "K": "1/s, linear drag (x, y, z, phi, theta, psi); 0 unless identified",
    "kf": "N/(rad/s)^2, thrust per rotor = kf w^2",
    "km": "N m/(rad/s)^2, yaw torque per rotor = km w^2 (km/kf: the torque/thrust ratio, m)",
    "arm": "m, centre to rotor axis",
    "w_min": "rad/s, lowest rotor speed (a minimum thrust kf w_min^2)",
    "w_max": "rad/s, highest rotor speed (thrust-to-weight 4 kf w_max^2 / (m g))",
    "tau_up": "s, motor time constant speeding up",
    "tau_down": "s, slowing down",
}
PLANT_KEYS = ("g", "m", "Jx", "Jy", "Jz", "Jxy", "Jxz", "Jyz", "Jr", "K")
ACTUATOR_KEYS = ("kf", "km", "arm", "w_min", "w_max", "tau_up", "tau_down")


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, float):
        return f"{v:.6g}" if ("e" in f"{v:.6g}" or "." in f"{v:.6g}") else f"{v:.6g}.0"
    return repr(v) if not isinstance(v, str) else f'"{v}"'


def _table(name: str, values: dict, keys) -> list[str]:
    lines = [f"[{name}]"]
    for k in keys:
        if k in values:
            lines.append(f"{k + ' = ' + _value(values[k]):<30} # {UNITS[k]}")
    return lines


def airframe_file(name: str, base: str, raw: dict, gains: dict, note: str) -> str:
    """The text of the file: ``extends = base``, then ``raw``'s plant and rotor values and
    ``gains`` (a ``[gains]`` table), with ``note`` (where the values came from) on top."""
    today = datetime.date.today().isoformat()
    head = [
        f"# {name}: a jaxsmc airframe (jaxsmc airframe init, {today}). {note}",
        f"# Everything not set here comes from {base!r}: see it with  jaxsmc show-config --preset FILE",
        "# Check each value against your airframe; simulate with  jaxsmc simulate --preset FILE.",
        f'extends = "{base}"',
        "",
    ]
    plant = [k for k in PLANT_KEYS if k in raw["plant"]]
    body = _table("plant", raw["plant"], plant) + [""]
    if raw.get("actuator", {}).get("kind") == "rotors":
        body += _table("actuator", raw["actuator"], ACTUATOR_KEYS) + [""]
    body.append("[gains]  # start gains: the base's scaled to these motors (jaxsmc.airframe.start)")
    body += [f"{k} = {_value(v)}" for k, v in gains.items()]
    return "\n".join(head + body) + "\n"


def write_airframe(path: str | Path, source: str, *, base: str | None = None, overrides=()) -> dict:
    """Write the starting file ``path`` of an airframe from ``source``: a packaged preset or a
    config file (its values), or ``drone-models:NAME`` (that identified set on the ``base``
    preset, default ``crazyflie``), then ``overrides`` (``--set``). Refuses an existing ``path``
    and an airframe that does not load (one that cannot hover included). Returns ``path``,
    ``raw`` (the airframe as it loads) and ``info`` (the drone-models fit, if any)."""
    path = Path(path)
    if path.suffix != ".toml":
        raise ConfigError(f"airframe init: {path} must be a .toml file")
    if path.exists():
        raise ConfigError(f"airframe init: {path} exists; choose another name or remove it")
    info: dict = {}
    if source.startswith("drone-models:"):
        name = source.split(":", 1)[1]
        base = base or "crazyflie"
        plant, actuator, info = DM.from_drone_models(DM.load_drone_models(name))
        sets = [f"plant.{k}={_value(v)}" for k, v in plant.items()]
        sets += [f"actuator.{k}={_value(v)}" for k, v in actuator.items()]
        note = (
            f"Plant and rotors: drone-models' {name} (jaxsmc.airframe.drone_models; thrust fit within "
            f"{100 * info['kf_fit_error']:.1f} %)."
        )
    else:
        if base is not None:
            raise ConfigError("airframe init: --base goes with --from drone-models:NAME")
        base, sets, note = source, [], f"Started from {source!r}."
    base_raw = load(base)
    raw = load(base, overrides=[*sets, *overrides])
    gains = dict(raw["gains"])
    if raw["actuator"].get("kind") == "rotors" and base_raw["actuator"].get("kind") == "rotors":
        gains = start_gains(base_raw["gains"], base_raw["actuator"]["tau_up"], raw["actuator"]["tau_up"])
    # a file base is named relative to the new file, as `extends` reads it
    ext = os.path.relpath(Path(base).resolve(), path.resolve().parent) if base.endswith(".toml") else base
    text = airframe_file(path.stem, ext, raw, gains, note)
    pid = _pid_file(path, ext, base_raw, raw)
    trial = path.with_name(f".{path.stem}.trial.toml")  # beside it, so that `extends` resolves alike
    trial_pid = trial.with_name(f"{trial.stem}-pid.toml")
    try:
        trial.write_text(text)
        loaded = load(str(trial))  # the files must load as written
        if pid is not None:
            trial_pid.write_text(pid)
            load(str(trial), overrides=["controller.kind=pid"], quiet=True)  # its note names the trial
    finally:
        trial.unlink(missing_ok=True)
        trial_pid.unlink(missing_ok=True)
    atomic_write(path, text)
    paths = [path]
    if pid is not None:
        paths.append(atomic_write(path.with_name(f"{path.stem}-pid.toml"), pid))
    return {"path": path, "paths": paths, "raw": loaded, "info": info}


def _pid_file(path: Path, base: str, base_raw: dict, raw: dict) -> str | None:
    """The text of ``<stem>-pid.toml``: the base's own PID (its settings and gains, scaled to
    these motors), which ``--set controller.kind=pid`` on the new file takes; None without one."""
    src = packaged_controller_file(base if not base.endswith(".toml") else str(path.parent / base), "pid")
    if src is None or raw["actuator"].get("kind") != "rotors":
        return None
    if path.with_name(f"{path.stem}-pid.toml").exists():
        raise ConfigError(f"airframe init: {path.stem}-pid.toml exists beside {path}; remove it or rename")
    data = tomllib.loads(src.read_text())
    gains = start_pid_gains(data["gains"], base_raw["actuator"]["tau_up"], raw["actuator"]["tau_up"])
    lines = [
        f"# The cascaded PID of {path.name}: {base!r}'s ({src.name}) with its gains scaled to these",
        "# motors (jaxsmc.airframe.start); --set controller.kind=pid on the airframe takes it.",
        "[controller]",
        *(f"{k} = {_value(v)}" for k, v in data["controller"].items()),
        "",
        "[gains]",
        *(f"{k} = {_value(v)}" for k, v in gains.items()),
    ]
    return "\n".join(lines) + "\n"
