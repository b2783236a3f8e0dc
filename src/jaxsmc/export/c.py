r"""The discrete controller step as dependency-free C99 (``jaxsmc export --to c``).

:func:`export_c` writes, for a validated config (its controller, gains, nominal airframe and
actuator):

* ``jaxsmc_ctrl.h``: the state struct ``jsmc_state``, the reference ``jsmc_ref`` and the two
  functions ``jsmc_init`` and ``jsmc_step`` (one call per controller sample);
* ``jaxsmc_ctrl.c``: the step, line for line with :mod:`jaxsmc.control.smc` (the sliding-mode
  cascade: surfaces ``itsmc``, ``lsmc``, ``tsmc``; switching laws ``adaptive_st``,
  ``adaptive_st_proj``; the limits and the anti-windup schemes) or :mod:`jaxsmc.control.pid`,
  with the rotors' mixer and desaturation (:mod:`jaxsmc.dynamics.rotors`) when the airframe has
  rotors;
* ``jaxsmc_gains.h``: every number the step uses, as ``static const`` arrays and macros (the gains,
  the nominal model's coefficients, the limits, the mixer's rows), each at full float64 precision;
* ``jaxsmc_replay.c``: a driver that runs the step on recorded inputs (the check of
  ``tests/test_export_c.py``: every command equal to the JAX step's to 1e-9 over a 10 s run).

:func:`replay_jax` is the JAX side of that check: the controller's ``init`` and ``step`` of a
config scanned over recorded measurements and reference samples. A config whose stages have no C
version (a plug-in surface or law, another actuator) is a :class:`~jaxsmc.sim.config.ConfigError`
naming the stage, before anything is written.
"""

from __future__ import annotations

import math
from importlib import resources
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from .. import __version__
from .._schema import ConfigError
from ..control import references
from ..control.smc import ControllerState
from ..dynamics import rotors as R
from ..io import atomic_write
from ..sim.built import Config, build

SURFACES = ("itsmc", "lsmc", "tsmc")
SWITCHING = ("adaptive_st", "adaptive_st_proj")
ANTI_WINDUP = {"off": 0, "backcalc": 1, "conditioned": 2}
DESATURATION = {"sequential": 0, "clip": 1, "crazyflie": 2}
SMC_GAINS = (
    "lam1", "lam2", "gam1", "gam2", "rho", "beta", "lam_t", "e_floor",
    "eps", "vartheta", "mu", "zetam", "eta", "tau", "zeta1_0", "zeta1_max",
)  # fmt: skip
PID_GAINS = ("kp", "kv", "ki", "kd", "wd", "i_max")
SOURCES = ("jaxsmc_ctrl.h", "jaxsmc_ctrl.c", "jaxsmc_replay.c")


def check_exportable(raw: dict) -> str:
    """The controller kind of ``raw`` if its stages have a C version; a one-line
    :class:`ConfigError` naming the stage otherwise."""
    c, a = raw["controller"], raw["actuator"]
    kind = c["kind"]
    if kind == "smc":
        if c["surface"] not in SURFACES:
            raise ConfigError(f"export: surface {c['surface']!r} has no C version (C: {', '.join(SURFACES)})")
        if c["switching"] not in SWITCHING:
            raise ConfigError(
                f"export: switching law {c['switching']!r} has no C version (C: {', '.join(SWITCHING)})"
            )
    elif kind != "pid":
        raise ConfigError(f"export: controller {kind!r} has no C version (C: smc, pid)")
    if a["kind"] not in ("ideal", "rotors"):
        raise ConfigError(f"export: actuator {a['kind']!r} has no C version (C: ideal, rotors)")
    if raw["sim"].get("delay", 0):
        raise ConfigError(
            "export: sim.delay is the simulator's sensing model, not the controller's; set it to 0"
        )
    return kind


def _num(v: float) -> str:
    v = float(v)
    if math.isinf(v):
        return "INFINITY" if v > 0 else "-INFINITY"
    return repr(v)


def _array(name: str, values) -> str:
    vals = [_num(v) for v in np.asarray(values, np.float64).reshape(-1)]
    return f"static const double {name}[{len(vals)}] = {{{', '.join(vals)}}};"


def gains_header(raw: dict, cfg: Config) -> str:
    """The text of ``jaxsmc_gains.h`` for ``raw`` and its float64 config ``cfg``."""
    kind = check_exportable(raw)
    c = raw["controller"]
    params = cfg.controller_params()
    p = params.plant
    g = params.gains
    wn = cfg.controller_leaves.wn if kind == "smc" else 0.0  # the PID has no command filter
    lim = params.limits  # smc and pid (check_exportable) both know their limits
    rotors = raw["actuator"]["kind"] == "rotors"
    aw = ANTI_WINDUP[c.get("anti_windup", "off")] if (kind == "smc" and lim is not None) else 0
    lines = [
        f"/* jaxsmc_gains.h: written by jaxsmc {__version__} (jaxsmc export --to c). Controller "
        f"{kind!r}, {c.get('surface', '')} {c.get('switching', '')}; every value float64. */",
        "#ifndef JAXSMC_GAINS_H",
        "#define JAXSMC_GAINS_H",
        "#include <math.h>",
        "",
        f"#define JSMC_CONTROLLER_SMC {int(kind == 'smc')}",
        f"#define JSMC_SURFACE {SURFACES.index(c['surface']) if kind == 'smc' else 0}",
        f"#define JSMC_PROJECTION {int(c.get('switching') == 'adaptive_st_proj')}",
        f"#define JSMC_LIMITS {int(lim is not None)}",
        f"#define JSMC_ANTI_WINDUP {aw}",
        f"#define JSMC_TILT_YAW_MEASURED {int(c.get('tilt_yaw') == 'measured')}",
        f"#define JSMC_ROTORS {int(rotors)}",
        f"#define JSMC_DESAT {DESATURATION.get(raw['actuator'].get('desaturation', 'sequential'), 0)}",
        f"#define JSMC_DT {_num(cfg.sim.dt)}  /* s, the controller period */",
        "",
        "/* the nominal model the controller knows: mass (kg), gravity (m/s^2), eq. (1)'s coefficients */",
        f"#define JSMC_M {_num(p.m)}",
        f"#define JSMC_G {_num(p.g)}",
        f"#define JSMC_OMEGA_R {_num(p.Omega_r)}",
        _array("JSMC_A", p.a),
        _array("JSMC_B", p.b),
        _array("JSMC_C", p.c),
        _array("JSMC_F", p.f),
        f"#define JSMC_WN {_num(float(wn))}  /* rad/s, the command filter */",
        f"#define JSMC_AW_TIME {_num(c.get('aw_time', 0.05))}  /* s, back-calculation time */",
    ]
    if lim is not None:
        lines += [
            f"#define JSMC_TILT_MAX {_num(lim.tilt_max)}  /* rad */",
            f"#define JSMC_U1_MIN {_num(lim.U1_min)}  /* N */",
            f"#define JSMC_U1_MAX {_num(lim.U1_max)}  /* N */",
        ]
    if rotors:
        ap = cfg.actuator_params if cfg.nominal_actuator is None else cfg.nominal_actuator
        rows, norms = R._rows(raw["actuator"]["layout"], ap)
        lines += [
            "/* the mixer U = M T of the rotor thrusts T (N): its rows, their squared norms */",
            "static const double JSMC_ROWS[4][4] = {"
            + ", ".join("{" + ", ".join(_num(v) for v in row) + "}" for row in rows)
            + "};",
            _array("JSMC_NORMS", norms),
            _array("JSMC_SPIN", R.SPIN),
            f"#define JSMC_KF {_num(ap.kf)}  /* N/(rad/s)^2 */",
            f"#define JSMC_T_MIN {_num(ap.T_min)}  /* N per rotor */",
            f"#define JSMC_T_MAX {_num(ap.T_max)}  /* N per rotor */",
        ]
    names = SMC_GAINS if kind == "smc" else PID_GAINS
    lines.append("")
    lines.append("/* the gains, channels (x, y, z, phi, theta, psi); zeros for gains of other stages */")
    for n in names:
        vals = np.asarray(g[n]) if n in g else np.zeros(6)
        lines.append(_array(f"JSMC_{n.upper()}", vals))
    lines += ["", "#endif", ""]
    return "\n".join(lines)


def export_c(raw: dict, out: str | Path) -> list[Path]:
    """Write the C files of the module docstring for the validated ``raw`` into ``out``."""
    check_exportable(raw)
    jax.config.update("jax_enable_x64", True)  # the header's numbers at float64, as the C step's
    header = gains_header(raw, build(raw, np.float64))
    out = Path(out)
    paths = [atomic_write(out / "jaxsmc_gains.h", header)]
    src = resources.files("jaxsmc").joinpath("export", "c")
    for name in SOURCES:
        paths.append(atomic_write(out / name, src.joinpath(name).read_text()))
    return paths


def reference_samples(cfg: Config, n: int) -> np.ndarray:
    """The reference at the first ``n`` samples, ``(n, 12)``: position, velocity, acceleration
    (3 each), then yaw and its two rates."""
    t = jnp.arange(n, dtype=cfg.x0.dtype) * cfg.sim.dt
    r, dr, ddr = jax.vmap(lambda s: references.at(cfg.reference, s))(t)
    r, dr, ddr = (np.asarray(a) for a in (r, dr, ddr))
    return np.concatenate([r[:, :3], dr[:, :3], ddr[:, :3], r[:, 3:], dr[:, 3:], ddr[:, 3:]], axis=1)


STATE_SIZE = 34
"""Doubles in a ``jsmc_state``."""


def c_state(cs) -> jax.Array:
    """A JAX controller memory as the ``jsmc_state`` fields in order ``(34,)`` (the other
    controller's fields zero)."""
    z3 = jnp.zeros(3)
    if isinstance(cs, ControllerState):  # the sliding-mode cascade
        surf = lambda a: a if isinstance(a, jax.Array) and a.shape == (3,) else z3  # noqa: E731
        parts = [surf(cs.surf_p), surf(cs.surf_a), cs.st_p.v, cs.st_p.zeta1, cs.st_a.v, cs.st_a.zeta1]
        parts += [cs.filt_angle, cs.filt_rate, z3, z3, z3, z3]
    else:  # the PID
        parts = [z3] * 6 + [jnp.zeros(2), jnp.zeros(2), cs.i_p, cs.i_a, cs.w_p, cs.w_a]
    return jnp.concatenate([jnp.asarray(p, jnp.float64).reshape(-1) for p in parts])


def replay_jax(cfg: Config, ys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The JAX controller of the unbatched ``cfg`` on the measurements ``ys (n, 12)`` at the
    samples ``k dt``: ``init`` at the first, ``step`` at every one. Returns ``(out, states)``:
    ``out (n, 8)`` the command ``U`` and the rotor speed commands (zeros without rotors), as the
    rollout hands them to the actuator; ``states (n + 1, 34)`` the memory before each step and
    after the last (:func:`c_state`)."""
    ctrl, act = cfg.controller, cfg.actuator
    params = ctrl.params(cfg)
    dt = cfg.sim.dt
    ys_j = jnp.asarray(ys, cfg.x0.dtype)

    def body(cs, k_y):
        k, y = k_y
        t = k.astype(ys_j.dtype) * dt
        out = ctrl.step(cs, y, t, cfg.reference, params, dt, cfg.ops)
        cmd = out.actuator_cmd
        if cmd is None:
            cmd = act.prepare(out.u, cfg.actuator_params, cfg.ops)
        # the rotors' speed commands; the ideal actuator's command is U itself
        w = cmd["omega_cmd"] if isinstance(cmd, dict) else jnp.zeros(4, ys_j.dtype)
        return out.state, (jnp.concatenate([out.u, w]), c_state(out.state))

    @jax.jit
    def run(ys):
        cs = ctrl.init(ys[0], jnp.zeros((), ys.dtype), cfg.reference, params, cfg.ops)
        first = c_state(cs)
        last, (out, after) = jax.lax.scan(body, cs, (jnp.arange(ys.shape[0]), ys))
        return out, jnp.concatenate([first[None], after])

    out, states = run(ys_j)
    return np.asarray(out), np.asarray(states)
