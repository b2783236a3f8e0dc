"""The controller step exported as C99 (jaxsmc export --to c) against the JAX step, in float64, on
the inputs of a 10 s JAX rollout of every airframe preset: from the same memory at every step the
commands and the next memory agree to 1e-10; carrying its own memory over the whole run, the C step
stays within 1e-9 where the controller's recursion does not amplify rounding (where it does, the
JAX step itself, its inputs perturbed by 1e-15, drifts past 1e-6: :data:`AMPLIFYING`). Compiled
with the system's C compiler; skipped, with the reason, where there is none."""

import shutil
import struct
import subprocess
from pathlib import Path

import jax
import numpy as np
import pytest

import jaxsmc
from jaxsmc.cli import main
from jaxsmc.export import STATE_SIZE, export_c, reference_samples, replay_jax

CC = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler (cc, gcc or clang) on this machine")

CASES = {
    "paper": ("paper", []),
    "paper-rotors": ("paper-rotors", []),
    "crazyflie": ("crazyflie", []),
    "quad1kg": ("quad1kg", []),
    "crazyflie-pid": ("crazyflie", ["controller.kind=pid"]),
    "paper-rotors-pid": ("paper-rotors", ["controller.kind=pid"]),
    "quad1kg-pid": ("quad1kg", ["controller.kind=pid"]),
    "paper-lsmc": ("paper", ["controller.surface=lsmc"]),
    "paper-tsmc": ("paper", ["controller.surface=tsmc"]),
    "crazyflie-capped": ("crazyflie", ["actuator.desaturation=crazyflie"]),
    "paper-rotors-clip-backcalc": (
        "paper-rotors",
        ["actuator.desaturation=clip", "controller.surface=lsmc", "controller.anti_windup=backcalc"],
    ),
}

AMPLIFYING = {"quad1kg", "paper-rotors-clip-backcalc"}
"""Configurations whose controller memory amplifies a rounding difference past 1e-9 within 10 s
(measured: inputs perturbed by 1e-15 move the JAX step's own commands by more than 1e-6)."""


def _compile(raw, tmp):
    assert jax.config.jax_enable_x64  # tests/conftest.py: the comparison is in float64
    export_c(raw, tmp)
    exe = tmp / "replay"
    args = [CC, "-std=c99", "-O2", "-Wall", "-Wextra", "-pedantic", "-Werror", "-o", str(exe)]
    p = subprocess.run(
        [*args, str(tmp / "jaxsmc_ctrl.c"), str(tmp / "jaxsmc_replay.c"), "-lm"], capture_output=True
    )
    assert p.returncode == 0, p.stderr.decode()
    return exe


def _run(exe, ys, ref, states=None):
    n = ys.shape[0]
    rec = np.concatenate([ys, ref] + ([] if states is None else [states]), axis=1)
    p = subprocess.run(
        [str(exe), *(["--state"] if states is not None else [])],
        input=struct.pack("<q", n) + rec.astype("<f8").tobytes(),
        capture_output=True,
        check=True,
    )
    out = np.frombuffer(p.stdout, "<f8").reshape(n, 8 + STATE_SIZE)
    return out[:, :8], out[:, 8:]


def _rel(a, b):
    return np.abs(a - b) / np.maximum(np.abs(b), 1.0)


def _case(name):
    preset, over = CASES[name]
    raw = jaxsmc.load(preset, overrides=[*over, "sim.T=10"])
    cfg = jaxsmc.build(raw, np.float64)
    ys = np.asarray(jaxsmc.simulate(cfg).traj.x)
    return raw, cfg, ys, reference_samples(cfg, ys.shape[0])


@needs_cc
@pytest.mark.parametrize("name", CASES)
def test_the_c_step_is_the_jax_step(name, tmp_path):
    raw, cfg, ys, ref = _case(name)
    want, states = replay_jax(cfg, ys)
    exe = _compile(raw, tmp_path)
    # from the JAX memory before every step: the commands and the memory after it
    got, after = _run(exe, ys, ref, states[:-1])
    assert _rel(got, want).max() <= 1e-10, name
    assert _rel(after, states[1:]).max() <= 1e-10, name
    # its own memory over the whole 10 s run
    own, _ = _run(exe, ys, ref)
    drift = _rel(own, want).max()
    if name not in AMPLIFYING:
        assert drift <= 1e-9, (name, drift)
    else:  # the recursion amplifies rounding: the JAX step itself, inputs off by 1e-15, drifts past 1e-6
        noisy = ys * (1 + 1e-15 * np.random.default_rng(0).standard_normal(ys.shape))
        assert _rel(replay_jax(cfg, noisy)[0], want).max() > 1e-6, name


def test_the_export_writes_its_files_and_refuses_what_has_no_c(tmp_path, capsys):
    out = tmp_path / "c"
    assert main(["export", "--preset", "crazyflie", "--to", "c", str(out)]) == 0
    assert {p.name for p in out.iterdir()} == {
        "jaxsmc_ctrl.h",
        "jaxsmc_ctrl.c",
        "jaxsmc_gains.h",
        "jaxsmc_replay.c",
    }
    header = (out / "jaxsmc_gains.h").read_text()
    assert "#define JSMC_PROJECTION 1" in header and "#define JSMC_ANTI_WINDUP 2" in header
    capsys.readouterr()
    bad = tmp_path / "bad"
    assert main(["export", "--preset", "crazyflie", "--set", "sim.delay=1", "--to", "c", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert "export: sim.delay" in err and len(err.splitlines()) == 1 and not bad.exists()
    assert main(["export", "--preset", "paper", "--to", "rust", str(bad)]) == 2
    assert "--to: 'rust'" in capsys.readouterr().err and not bad.exists()
    plugin = str(Path(__file__).parent / "plugins" / "fast_tsmc.py")
    assert main(["export", "--plugin", plugin, "--surface", "fast_tsmc", "--to", "c", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert "export: surface 'fast_tsmc' has no C version" in err and len(err.splitlines()) == 1
    assert not bad.exists()
