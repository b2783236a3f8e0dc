"""The actuator stage (jaxsmc.dynamics.actuators): the ideal actuator is the identity, in and out
of a rollout."""

import dataclasses

import jax.numpy as jnp
import numpy as np

import jaxsmc
from jaxsmc import registry
from jaxsmc.contracts import Actuator
from jaxsmc.dynamics.actuators import Ideal


def test_ideal_returns_the_command_and_keeps_no_memory():
    u = jnp.asarray([[24.5, 1.0], [0.1, -0.2], [0.0, 3.0], [-1.0, 0.5]])
    act = Ideal()
    assert act.init(u, ()) == ()
    out, state, info = act.step((), u, (), 1e-3)
    assert out is u and state == () and info == {}
    assert isinstance(registry.ACTUATORS["ideal"], Ideal)


@dataclasses.dataclass(frozen=True)
class _Halved(Actuator):
    """Not the identity: the plant gets half the command."""

    name = "halved"
    init = staticmethod(Ideal.init)

    @staticmethod
    def step(state, u, params, h, ops=None):
        return 0.5 * u, state, {}


def test_a_rollout_with_the_ideal_actuator_is_the_paper_run():
    paper = jaxsmc.build(jaxsmc.load("paper", overrides=["sim.T=0.2"]), np.float64)
    ideal = jaxsmc.build(jaxsmc.load("paper", overrides=["sim.T=0.2", "actuator.kind=ideal"]), np.float64)
    assert isinstance(paper.actuator, Ideal)
    a, b = jaxsmc.simulate(paper), jaxsmc.simulate(ideal)
    for name in ("x", "U", "e"):
        np.testing.assert_array_equal(np.asarray(getattr(a.traj, name)), np.asarray(getattr(b.traj, name)))
    # the stage is in the loop: another actuator changes what the plant receives from step 0 on
    half = jaxsmc.simulate(dataclasses.replace(paper, actuator=_Halved()))
    np.testing.assert_allclose(np.asarray(half.traj.U)[0], 0.5 * np.asarray(a.traj.U)[0], rtol=1e-15)
    assert not np.array_equal(np.asarray(half.traj.x)[-1], np.asarray(a.traj.x)[-1])
