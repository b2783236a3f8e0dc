"""float64 paper trajectories agree with the independent NumPy implementation of SPEC.md."""

import numpy as np
import pytest
import spec_reference as R

import jaxsmc

KEYS = ("x", "U", "e", "S", "zeta1")


def _jaxsmc(surface, overrides):
    cfg = jaxsmc.build(jaxsmc.load("paper", surface=surface, overrides=overrides), np.float64)
    return jaxsmc.simulate(cfg)


@pytest.mark.parametrize("surface", ["itsmc", "tsmc"])
def test_first_five_seconds_agree(surface):
    ref = R.simulate(surface, T=5.0)
    res = _jaxsmc(surface, ["sim.T=5"])
    assert not bool(res.metrics.diverged)
    np.testing.assert_allclose(np.asarray(res.traj.t), ref["t"], atol=1e-12, rtol=0)
    for k in KEYS:
        np.testing.assert_allclose(np.asarray(getattr(res.traj, k)), ref[k], atol=1e-6, rtol=0, err_msg=k)


@pytest.mark.parametrize("surface,amplitude,T,wn", [("itsmc", 2.5, 3.0, 200.0), ("tsmc", 0.0, 2.0, 150.0)])
def test_agreement_under_overrides(surface, amplitude, T, wn):
    ref = R.simulate(surface, T=T, amplitude=amplitude, wn=wn)
    res = _jaxsmc(surface, [f"sim.T={T}", f"disturbance.amplitude={amplitude}", f"controller.wn={wn}"])
    assert res.traj.x.shape == (round(T / 1e-3), 12)
    for k in KEYS:
        np.testing.assert_allclose(np.asarray(getattr(res.traj, k)), ref[k], atol=1e-6, rtol=0, err_msg=k)


def test_lsmc_agrees_until_it_diverges():
    ref = R.simulate("lsmc", T=0.2)
    res = _jaxsmc("lsmc", ["sim.T=0.2"])
    np.testing.assert_allclose(np.asarray(res.traj.x), ref["x"], atol=1e-6, rtol=1e-9)
