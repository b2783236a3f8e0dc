"""The sliding-mode cascade (jaxsmc.control.smc): properties with known answers."""

import numpy as np

import jaxsmc


def test_closed_loop_hover_needs_only_gravity_cancelling_thrust(paper_raw):
    """At the hover set-point with no disturbance the controller outputs U = (m g, 0, 0, 0) and the
    errors stay exactly zero, for every surface."""
    for surface in ("itsmc", "lsmc", "tsmc"):
        raw = jaxsmc.sim.config.apply_overrides(
            paper_raw,
            {
                "reference.kind": "hover",
                "reference.target": [0.5, -0.5, 2.0],
                "disturbance.amplitude": 0.0,
                "controller.surface": surface,
                "sim.T": 2.0,
                "sim.x0": [0.5, 0, -0.5, 0, 2.0, 0, 0, 0, 0, 0, 0, 0],
            },
        )
        cfg = jaxsmc.build(jaxsmc.sim.config.validate(raw), np.float64)
        res = jaxsmc.simulate(cfg)
        U = np.asarray(res.traj.U)
        np.testing.assert_allclose(U[:, 0], 2.5 * 9.8, rtol=1e-12)
        np.testing.assert_allclose(U[:, 1:], 0.0, atol=1e-12)
        assert np.max(np.abs(np.asarray(res.traj.e))) < 1e-12
        assert not bool(res.metrics.diverged)
