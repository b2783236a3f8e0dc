"""The package's front: subpackages under their own names, no second (flat) API."""

import importlib
import types

import pytest

import jaxsmc


def test_subpackages_are_reachable_as_attributes():
    assert isinstance(jaxsmc.dynamics, types.ModuleType)
    assert jaxsmc.dynamics.plant.__name__ == "jaxsmc.dynamics.plant"
    assert jaxsmc.dynamics.quadrotor.dynamics(*_hover()).shape == (12,)


def _hover():
    import jax.numpy as jnp

    p = jaxsmc.build(jaxsmc.load("paper")).plant
    return jnp.zeros(12), jnp.asarray([float(p.m * p.g), 0.0, 0.0, 0.0]), jnp.zeros(6), p


@pytest.mark.parametrize("old", ["plant", "scenarios", "tuning", "config", "evaluate", "surfaces"])
def test_the_flat_layout_is_gone(old):
    with pytest.raises(ModuleNotFoundError):
        importlib.import_module(f"jaxsmc.{old}")
    assert not hasattr(jaxsmc, old)
    assert callable(jaxsmc.rollout)  # the function; its module is jaxsmc.sim.rollout


def test_init_only_re_exports():
    for name in jaxsmc.__all__:
        obj = getattr(jaxsmc, name)
        if isinstance(obj, types.ModuleType):
            assert obj.__name__.startswith("jaxsmc."), name
        elif name != "__version__":
            assert obj.__module__ != "jaxsmc", name


def test_no_source_module_is_over_450_lines():
    from pathlib import Path

    src = Path(jaxsmc.__file__).parent
    long = {
        str(p.relative_to(src)): n for p in src.rglob("*.py") if (n := len(p.read_text().splitlines())) > 450
    }
    assert not long, f"split these modules (lines): {long}"
