"""Sliding surfaces (jaxsmc.control.surfaces): S of each surface, its equivalent-control correction,
and the built-in gain tables."""

import jax
import jax.numpy as jnp
import numpy as np

import jaxsmc
from jaxsmc import registry
from jaxsmc._math import sig
from jaxsmc.control.gains import Gains
from jaxsmc.control.surfaces import ITSMC, LSMC, TSMC
from jaxsmc.control.surrogates import EXACT

E = jnp.asarray([0.3, -0.02, 1.5])
DE = jnp.asarray([-0.7, 0.4, 0.05])
G = Gains(
    lam1=jnp.asarray([90.0, 80.0, 70.0]),
    lam2=jnp.asarray([20.0, 20.0, 30.0]),
    gam1=jnp.asarray([0.95, 0.9, 0.6]),
    gam2=jnp.asarray([0.8, 0.7, 0.5]),
    rho=jnp.asarray([40.0, 2.0, 5.0]),
    beta=jnp.asarray([2.0, 10.0, 5.0]),
    lam_t=jnp.asarray([0.5, 0.9, 0.7]),
    e_floor=jnp.full(3, 1e-3),
)


def test_itsmc_starts_on_the_surface_and_integrates_eq_5():
    s = ITSMC()
    I0 = s.init(E, DE, G)
    S, acc, dI = s(E, DE, I0, G, EXACT)
    np.testing.assert_array_equal(np.asarray(S), 0.0)
    want = G.lam1 * sig(E, G.gam1) + G.lam2 * sig(DE, G.gam2)
    np.testing.assert_allclose(np.asarray(dI), np.asarray(want), rtol=1e-15)
    np.testing.assert_array_equal(np.asarray(acc), -np.asarray(dI))
    S1, _, _ = s(E, DE, I0 + 0.25, G, EXACT)  # S = de + I
    np.testing.assert_allclose(np.asarray(S1), 0.25, rtol=1e-14)


def test_lsmc_and_tsmc_have_their_closed_forms():
    S, acc, st = LSMC()(E, DE, LSMC.init(E, DE, G), G, EXACT)
    np.testing.assert_allclose(np.asarray(S), np.asarray(DE + G.rho * E), rtol=1e-15)
    np.testing.assert_allclose(np.asarray(acc), np.asarray(-G.rho * DE), rtol=1e-15)
    assert st == ()
    S, acc, _ = TSMC()(E, DE, (), G, EXACT)
    e, lam = np.asarray(E), np.asarray(G.lam_t)
    np.testing.assert_allclose(np.asarray(S), DE + G.beta * np.sign(e) * np.abs(e) ** lam, rtol=1e-14)
    slope = G.beta * lam * np.maximum(np.abs(e), 1e-3) ** (lam - 1)
    np.testing.assert_allclose(np.asarray(acc), -slope * DE, rtol=1e-14)


def test_the_correction_holds_every_surface_still_on_the_nominal_model():
    """Moving along (e, de, state) at rates (de, acc_corr, dstate) leaves S unchanged: dS/dt = 0
    (for the TSMC where |e| is above its floor)."""
    for surf in (ITSMC(), LSMC(), TSMC()):
        st = surf.init(E, DE, G)
        _, acc, dst = surf(E, DE, st, G, EXACT)
        f = lambda e, de, s, surf=surf: surf(e, de, s, G, EXACT)[0]  # noqa: E731
        dS = jax.jvp(f, (E, DE, st), (DE, acc, dst))[1]
        np.testing.assert_allclose(np.asarray(dS), 0.0, atol=1e-12, err_msg=surf.name)


def test_builtin_surfaces_are_registered_with_disjoint_gains():
    tables = {name: registry.SURFACES[name] for name in ("itsmc", "lsmc", "tsmc")}
    for name, cls in (("itsmc", ITSMC), ("lsmc", LSMC), ("tsmc", TSMC)):
        assert isinstance(tables[name], cls) and tables[name].name == name
    names = [g for t in (*tables.values(), registry.SWITCHING["adaptive_st"]) for g in t.GAINS]
    assert len(names) == len(set(names)) == 4 + 1 + 3 + 7
    specs = jaxsmc.sim.config.gain_specs(jaxsmc.load("paper"))
    assert set(names) <= set(specs)
