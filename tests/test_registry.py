"""Plug-ins: a surface with a new gain from a file outside the package, interface checks that name
what is missing, entry points that fail naming their package."""

from pathlib import Path

import numpy as np
import pytest

import jaxsmc
from jaxsmc import registry
from jaxsmc._schema import pos
from jaxsmc.cli import main
from jaxsmc.contracts import Plant, Surface, SwitchingLaw
from jaxsmc.control.gains import GainSpec
from jaxsmc.sim.config import ConfigError, gain_specs
from jaxsmc.tuner import reparam as R

PLUGIN = Path(__file__).parent / "plugins" / "fast_tsmc.py"


def test_a_plugin_surface_brings_its_gain_into_schema_rollout_and_tuner():
    registry.load_plugin_file(PLUGIN)
    raw = jaxsmc.load("paper", surface="fast_tsmc", overrides=["sim.T=1"])
    assert raw["gains"]["alpha"] == [1.0] * 6  # the plug-in's default
    raw3 = jaxsmc.load("paper", surface="fast_tsmc", overrides=["sim.T=1", "gains.alpha=3"])
    assert raw3["gains"]["alpha"] == [3.0] * 6
    with pytest.raises(ConfigError, match=r"gains\.alpha: expected 6 values, got 2"):
        jaxsmc.load("paper", surface="fast_tsmc", overrides=["gains.alpha=[1,2]"])
    m1 = jaxsmc.simulate(jaxsmc.build(raw, np.float64)).metrics
    m3 = jaxsmc.simulate(jaxsmc.build(raw3, np.float64)).metrics
    assert not bool(m1.diverged) and not bool(m3.diverged)
    assert float(m1.rmse[0]) != float(m3.rmse[0])  # the gain acts
    params = R.make_params(["alpha", "lam1"], {"alpha": [0.5, 10.0]}, specs=gain_specs(raw))
    assert [(p.name, p.lo, p.hi, p.kind) for p in params][0] == ("alpha", 0.5, 10.0, "log")


class _NoCall(Surface):
    name = "broken"
    GAINS = {}

    def init(self, e, de, gains):
        return ()


def test_a_plugin_missing_a_method_is_named():
    with pytest.raises(registry.PluginError, match=r"surface plug-in 'broken' lacks __call__"):
        registry.register_surface(_NoCall())
    assert "broken" not in registry.SURFACES


def test_a_plugin_gain_that_clashes_or_is_not_a_gainspec_is_refused():
    class Clash(_NoCall):
        name = "clash"
        GAINS = {"lam1": jaxsmc.control.surfaces.ITSMC.GAINS["lam1"]}

        def __call__(self, *a):
            return a

    with pytest.raises(registry.PluginError, match=r"gain 'lam1' is already a gain of 'itsmc'"):
        registry.register_surface(Clash())
    Clash.GAINS = {"kappa": 1.0}
    with pytest.raises(registry.PluginError, match="GAINS must map gain names to GainSpec"):
        registry.register_surface(Clash())


@pytest.mark.parametrize(
    "spec,match",
    [
        (GainSpec(None, (0.1, 10.0), 1.0), r"gain 'kappa': field must be a jaxsmc._schema.Field, got None"),
        (GainSpec(pos(6), (10.0, 0.1), 1.0), r"gain 'kappa': bounds must be None or \(lo, hi\)"),
        (GainSpec(pos(6), (0.1, float("inf")), 1.0), r"bounds must be None or \(lo, hi\) with finite"),
        (GainSpec(pos(6), (0.1, 10.0), -1.0), r"gain 'kappa': default"),
    ],
)
def test_a_malformed_gainspec_is_refused_at_registration(spec, match):
    class Bad(_NoCall):
        name = "bad_gainspec"
        GAINS = {"kappa": spec}

        def __call__(self, *a):
            return a

    with pytest.raises(registry.PluginError, match=match):
        registry.register_surface(Bad())
    assert "bad_gainspec" not in registry.SURFACES


def test_a_plant_with_the_wrong_state_size_is_named_at_trace_time():
    import dataclasses

    from jaxsmc.dynamics.plant import Quadrotor

    @dataclasses.dataclass(frozen=True)
    class Short(Plant):
        name = "short"
        state_names, input_names, tracked = Quadrotor.state_names, Quadrotor.input_names, Quadrotor.tracked
        observe = staticmethod(Quadrotor.observe)

        @staticmethod
        def rhs(x, u, d, p):
            return x[:6]

    registry.register_plant(Short(), replace=True)
    cfg = jaxsmc.build(jaxsmc.load("paper", overrides=["sim.T=0.01"]))
    cfg = dataclasses.replace(cfg, model=Short())
    with pytest.raises(registry.PluginError, match=r"plant plug-in 'short': rhs returns shape \(6,\)"):
        jaxsmc.simulate(cfg)


def test_an_entry_point_that_fails_names_its_package(tmp_path, monkeypatch):
    dist = tmp_path / "badplug-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: badplug\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text("[jaxsmc.surfaces]\nnope = badplug_missing.module\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(registry, "_LOADED_ENTRY_POINTS", False)
    with pytest.raises(
        registry.PluginError, match=r"entry point 'nope' \(jaxsmc\.surfaces\) of package 'badplug' failed"
    ):
        registry.load_entry_points()


def test_an_entry_point_module_registers_its_plugin(tmp_path, monkeypatch):
    dist = tmp_path / "goodplug-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: goodplug\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text("[jaxsmc.surfaces]\nfast = goodplug_fast\n")
    (tmp_path / "goodplug_fast.py").write_text(PLUGIN.read_text())
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(registry, "_LOADED_ENTRY_POINTS", False)
    registry.SURFACES.pop("fast_tsmc", None)
    assert "jaxsmc.surfaces:fast" in registry.load_entry_points()
    assert "fast_tsmc" in registry.SURFACES


def test_the_cli_loads_a_plugin_file_and_runs_its_surface(tmp_path, capsys):
    from jaxsmc.cli import main

    out = tmp_path / "sim"
    assert (
        main(
            [
                "simulate",
                "--plugin",
                str(PLUGIN),
                "--surface",
                "fast_tsmc",
                "--set",
                "sim.T=0.3",
                "gains.alpha=2",
                "--no-figures",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    assert "fast_tsmc" in capsys.readouterr().out
    assert "alpha = [2.0, 2.0, 2.0, 2.0, 2.0, 2.0]" in (out / "config.toml").read_text()


def test_a_bad_plugin_file_is_one_line_exit_2_and_writes_nothing(tmp_path):
    import subprocess
    import sys

    bad = tmp_path / "bad.py"
    bad.write_text(
        "from jaxsmc import registry\nfrom jaxsmc.contracts import Surface\n\n"
        "class S(Surface):\n    name = 'half'\n    GAINS = {}\n"
        "    def init(self, e, de, g):\n        return ()\n\nregistry.register_surface(S())\n"
    )
    for plugin, needle in (
        (bad, "surface plug-in 'half' lacks __call__"),
        (tmp_path / "missing.py", "no such file"),
    ):
        out = tmp_path / "never"
        proc = subprocess.run(
            [sys.executable, "-m", "jaxsmc.cli", "simulate", "--plugin", str(plugin), "--out", str(out)],
            capture_output=True,
            text=True,
        )
        assert proc.returncode == 2, proc.stderr
        assert needle in proc.stderr and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
        assert not out.exists()


def test_a_law_without_adaptive_gains_runs_and_reports_none(tmp_path):
    registry.load_plugin_file(PLUGIN.parent / "fixed_st.py")
    try:
        raw = jaxsmc.load("paper", overrides=["controller.switching=fixed_st", "sim.T=0.5"])
        res = jaxsmc.simulate(jaxsmc.build(raw, np.float64))
        assert res.traj.zeta1 is None and "zeta1" not in res.traj.signals
        assert res.metrics.zeta1_end is None
        assert "zeta1_end" not in jaxsmc.io.metrics_dict(res.metrics)["errors"]["x"]
        assert np.all(np.isfinite(np.asarray(res.traj.x)))
        out = tmp_path / "sim"
        assert (
            main(
                [
                    "simulate",
                    "--set",
                    "controller.switching=fixed_st",
                    "--set",
                    "sim.T=0.5",
                    "--out",
                    str(out),
                ]
            )
            == 0
        )
        assert "zeta1" not in np.load(out / "trajectory.npz").files
    finally:
        registry.SWITCHING.pop("fixed_st", None)


def test_a_plugin_that_does_not_derive_from_its_contract_is_named():
    class Bare:
        name = "bare_law"
        GAINS = {}
        init = output = deriv = staticmethod(lambda *a: None)

    with pytest.raises(
        registry.PluginError,
        match=r"switching plug-in 'bare_law' \(Bare\) must derive from jaxsmc.contracts.SwitchingLaw",
    ):
        registry.register_switching(Bare())
    assert "bare_law" not in registry.SWITCHING


@pytest.mark.parametrize(
    "kind,base,members,lacks",
    [
        (
            "switching",
            SwitchingLaw,
            {"name": "half_law", "init": staticmethod(lambda g: ())},
            "output, deriv",
        ),
        ("plant", Plant, {"state_names": ("x",), "input_names": ("u",)}, "name, tracked, rhs, observe"),
    ],
)
def test_a_plugin_missing_required_members_names_them_all(kind, base, members, lacks):
    cls = type("P", (base,), members)
    with pytest.raises(registry.PluginError, match=rf"{kind} plug-in .* lacks {lacks} \("):
        registry.register(kind, cls())
