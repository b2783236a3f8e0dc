r"""Start gains for an airframe: a tuned airframe's gains rescaled by the ratio of bandwidths.

With :math:`\gamma` near 1 the ITSMC surface makes each channel
:math:`\ddot e + \lambda_2 \dot e + \lambda_1 e = 0` (eq. 5): a second-order loop of natural
frequency :math:`\sqrt{\lambda_1}` and damping :math:`\lambda_2 / (2\sqrt{\lambda_1})`. Rotors of
time constant :math:`\tau` limit the attitude loop to a bandwidth :math:`\omega_a \propto 1/\tau`,
and a cascade keeps its position loop a fixed factor slower. Moving gains that fly on an airframe
with motors of :math:`\tau_0` to motors of :math:`\tau` scales every frequency by
:math:`r = \tau_0/\tau`: :math:`\lambda_1` by :math:`r^2` (a frequency squared), :math:`\lambda_2`,
:math:`\varepsilon`, :math:`\zeta_m` and :math:`\eta` by :math:`r` (rates); the damping, the
exponents, :math:`\mu`, :math:`\tau` (the filter constants of the law) and the adaptive gain's
start and bound are kept. At :math:`r = 1` the gains are the base's.
"""

from __future__ import annotations

SQUARED = ("lam1",)
"""Gains that scale with a frequency squared."""
LINEAR = ("lam2", "eps", "zetam", "eta")
"""Gains that scale with a frequency."""


def scale_gains(gains: dict, r_position: float, r_attitude: float) -> dict:
    """``gains`` (a ``[gains]`` table: name -> six numbers, channels x, y, z, phi, theta, psi)
    with the frequencies of the position channels scaled by ``r_position`` and of the attitude
    channels by ``r_attitude``; other gains unchanged. Values keep four significant digits."""
    out = {}
    for key, vals in gains.items():
        if key not in SQUARED + LINEAR:
            out[key] = list(vals)
            continue
        p = 2 if key in SQUARED else 1
        out[key] = [
            float(f"{v * (r_position if i < 3 else r_attitude) ** p:.4g}") for i, v in enumerate(vals)
        ]
    return out


def start_gains(gains: dict, tau_base: float, tau: float) -> dict:
    """The gains of an airframe with motors of time constant ``tau_base`` (s) moved to motors of
    ``tau`` (s): both loops scaled by :math:`\\tau_{base}/\\tau` (module docstring)."""
    if not (tau_base > 0 and tau > 0):
        raise ValueError(f"time constants must be positive, got {tau_base} and {tau}")
    r = tau_base / tau
    return scale_gains(gains, r, r)


PID_RATES = {"kp": 1, "kv": 1, "ki": 2}
"""The PID's gains and the power of the frequency they scale with (:mod:`jaxsmc.control.pid`:
``kp``, ``kv`` 1/s, ``ki`` 1/s^2; ``kd``, the filter ``wd`` and the clamp ``i_max`` kept)."""


def start_pid_gains(gains: dict, tau_base: float, tau: float) -> dict:
    """A PID's gains (model-based: it commands accelerations) moved from motors of ``tau_base``
    to motors of ``tau`` (s): frequencies scaled by :math:`\tau_{base}/\tau` (:data:`PID_RATES`)."""
    r = tau_base / tau
    return {k: [float(f"{v * r ** PID_RATES.get(k, 0):.4g}") for v in vals] for k, vals in gains.items()}
