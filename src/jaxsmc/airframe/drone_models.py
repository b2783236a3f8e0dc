r"""Identified parameter sets of ``drone-models`` (``pip install jaxsmc[drone-models]``) as
jaxsmc airframes.

``drone-models`` ships each set in ``drone_models/data/params.toml``; it is read as data (the
package itself, with its CasADi and SciPy imports, is not imported). The conversion, per rotor:

* thrust :math:`T(n) = a_0 + a_1 n + a_2 n^2` of the rotor speed :math:`n` in rpm
  (``rpm2thrust``) becomes :math:`T = k_f\,\omega^2` with :math:`\omega = 2\pi n/60` rad/s:
  over the speeds between those of ``thrust_min`` and ``thrust_max``, :math:`k_f` minimises the
  largest relative error :math:`|k_f\omega^2/T(n) - 1|` (with :math:`r = T/\omega^2` monotone
  there, :math:`k_f = 2/(1/r_{min} + 1/r_{max})`), and the speed limits are set so that the thrust
  limits are exact, :math:`\omega_{min,max} = \sqrt{T_{min,max}/k_f}`. The curve's linear term
  makes :math:`r` vary by about 20 % over a Crazyflie's range, so :math:`\omega` is the
  quadratic-equivalent speed (the thrust it gives is within the reported error of the set's at the
  same rpm); :func:`from_drone_models` reports that largest relative error;
* yaw torque :math:`Q = c\,T` with :math:`c` = ``thrust2torque`` (m): :math:`k_m = c\,k_f`;
* arm: ``L`` is the moment arm about the roll and pitch axes of an x airframe (its mixing matrix
  has entries ±1), so the centre-to-rotor distance is :math:`\sqrt 2\,L`;
* motor response :math:`\dot n = k(n_{cmd} - n)` with :math:`k` = ``rotor_dyn_coef_simple``
  (1/s): :math:`\tau_{up} = \tau_{down} = 1/k`;
* mass ``mass``; inertia the diagonal of ``J`` (its products are zero there); propeller inertia
  ``prop_inertia``; no drag (``drag_matrix`` belongs to another model's rotor-drag term).
"""

from __future__ import annotations

import importlib.util
import math
import tomllib
from pathlib import Path

import numpy as np

from .._schema import ConfigError


def _params_file() -> Path:
    spec = importlib.util.find_spec("drone_models")
    if spec is None or not spec.submodule_search_locations:
        raise ConfigError(
            "--from drone-models:...: the drone-models package is not installed "
            "(pip install 'jaxsmc[drone-models]' or pip install drone-models)"
        )
    return Path(next(iter(spec.submodule_search_locations))) / "data" / "params.toml"


def load_drone_models(name: str, path: str | Path | None = None) -> dict:
    """The parameter table ``name`` (``cf2x_L250``, ...) of drone-models' ``params.toml`` (or of
    the file ``path``)."""
    sets = tomllib.loads(Path(path or _params_file()).read_text())
    if name not in sets:
        raise ConfigError(f"drone-models has no parameter set {name!r}; known: {', '.join(sorted(sets))}")
    return sets[name]


def _thrust(coef, rpm):
    return sum(c * rpm**i for i, c in enumerate(coef))


def _rpm_at(coef, thrust: float) -> float:
    """The speed (rpm) where the thrust curve reaches ``thrust`` (its largest real root)."""
    roots = np.roots(list(reversed([coef[0] - thrust, *coef[1:]])))
    real = [r.real for r in roots if abs(r.imag) < 1e-9 and r.real > 0]
    if not real:
        raise ConfigError(f"drone-models: the thrust curve never reaches {thrust:g} N")
    return max(real)


def from_drone_models(p: dict) -> tuple[dict, dict, dict]:
    """``([plant], [actuator], info)``: the values of a drone-models parameter table ``p`` (module
    docstring); ``info`` holds ``kf_fit_error`` (the fit's largest relative thrust error) and ``rpm``."""
    try:
        coef = [float(c) for c in p["rpm2thrust"]]
        t_min, t_max = float(p["thrust_min"]), float(p["thrust_max"])
        k = float(p["rotor_dyn_coef_simple"])
        J = np.asarray(p["J"], float)
        mass, L, c = float(p["mass"]), float(p["L"]), float(p["thrust2torque"])
    except KeyError as err:
        raise ConfigError(f"drone-models parameter set: no {err.args[0]!r}") from None
    n_lo, n_hi = _rpm_at(coef, t_min), _rpm_at(coef, t_max)
    n = np.linspace(n_lo, n_hi, 201)
    w = 2 * math.pi * n / 60
    T = _thrust(coef, n)
    r = T / w**2
    kf = float(2.0 / (1.0 / r.min() + 1.0 / r.max()))  # the minimax relative fit of T ~ kf w^2
    fit_err = float(np.max(np.abs(kf / r - 1.0)))
    g = -float(p.get("gravity_vec", [0.0, 0.0, -9.81])[2])
    plant = {
        "g": g,
        "m": mass,
        "Jx": float(J[0, 0]),
        "Jy": float(J[1, 1]),
        "Jz": float(J[2, 2]),
        "Jxy": float(J[0, 1]),
        "Jxz": float(J[0, 2]),
        "Jyz": float(J[1, 2]),
        "K": [0.0] * 6,
    }
    if "prop_inertia" in p:
        plant["Jr"] = float(p["prop_inertia"])
    actuator = {
        "kf": kf,
        "km": c * kf,
        "arm": math.sqrt(2.0) * L,
        "w_min": math.sqrt(t_min / kf),
        "w_max": math.sqrt(t_max / kf),
        "tau_up": 1.0 / k,
        "tau_down": 1.0 / k,
    }
    return plant, actuator, {"kf_fit_error": fit_err, "rpm": [n_lo, n_hi]}
