"""The tuning cost: normalised terms, the soft cap, the validation order, the chattering multiplier."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from tiny_tuning import tiny

from jaxsmc.sim.metrics import Metrics
from jaxsmc.tuner import cost as C
from jaxsmc.tuner.config import TuningError


def _metrics(B=3, diverged=None, seed=0):
    """Metrics of ``B`` made-up scenarios: positive terms, peaks below the safety levels."""
    rng = np.random.default_rng(seed)
    pos = lambda *shape: jnp.asarray(rng.uniform(0.5, 2.0, shape))  # noqa: E731
    peak = jnp.asarray(rng.uniform(0.1, 0.5, (6, B)))
    div = jnp.zeros(B, bool) if diverged is None else jnp.asarray(diverged)
    return Metrics(
        rmse=pos(6, B),
        ise=pos(6, B),
        iae=pos(6, B),
        itae=pos(6, B),
        peak_e=peak,
        conv_time=pos(6, B),
        converged=jnp.ones((6, B), bool),
        tv_rate=pos(4, B),
        tv_head=pos(4, B),
        hf_share=pos(4, B),
        effort=pos(4, B),
        peak_U=pos(4, B),
        diverged=div,
        t_div=jnp.full(B, jnp.inf),
        zeta1_end=pos(6, B),
        sat_share=jnp.zeros((1, B)),
    )


def test_cost_of_the_normalising_batch_is_one_per_term_plus_safety():
    """Normalised by their own means every term averages 1, so the mean cost is the sum of the
    weights plus the safety term (softplus of the peaks' margins, by hand)."""
    tc = tiny(cost={"w_effort": 0.1, "w_adapt": 0.2})
    c = tc.cost
    m = _metrics()
    total, terms = C.make_cost(tc, C.normalizers(m, tc))(m)
    for k in ("position", "attitude", "chatter", "effort", "adapt", "tracking"):
        assert float(jnp.mean(terms[k])) == pytest.approx(1.0, rel=1e-12), k
    sp = lambda x: np.log1p(np.exp(x))  # noqa: E731
    peak, tilt = np.max(np.asarray(m.peak_e)[:3], 0), np.max(np.asarray(m.peak_e)[3:5], 0)
    safety = sp((peak - c.e_safe) / (0.1 * c.e_safe)) + sp((tilt - c.a_safe) / (0.1 * c.a_safe))
    np.testing.assert_allclose(np.asarray(terms["safety"]), safety, rtol=1e-10)
    weights = c.w_position + c.w_attitude + c.w_chatter + c.w_effort + c.w_adapt
    assert float(jnp.mean(total)) == pytest.approx(weights + c.w_safety * safety.mean(), rel=1e-12)
    # the tracking cost is ITAE here (the default); ISE changes the position term only by the measure
    ise = tiny(cost={"tracking": "ise"})
    pos = C.make_cost(ise, C.normalizers(m, ise))(m)[1]["position"]
    P = jnp.sum(m.ise[:3], 0)
    np.testing.assert_allclose(np.asarray(pos), np.asarray(P / jnp.mean(P)))


def test_normalizers_skip_diverged_scenarios_and_need_one_that_did_not():
    tc = tiny()
    m = _metrics(diverged=[False, True, False])
    norm = C.normalizers(m, tc)
    assert norm["position"] == pytest.approx(float(np.mean(np.sum(np.asarray(m.itae)[:3][:, [0, 2]], 0))))
    with pytest.raises(TuningError, match="the starting gains diverge on all 3 reference scenarios"):
        C.normalizers(_metrics(diverged=[True] * 3), tc)


def test_chatter_estimate_continues_the_rate_after_the_transient():
    m = _metrics(B=2)
    est = C.chatter_estimate(m, 1.0, 5.0)
    np.testing.assert_allclose(np.asarray(est), np.asarray((m.tv_head + 4.0 * m.tv_rate) / 5.0))
    np.testing.assert_allclose(
        np.asarray(C.chatter_estimate(m._replace(tv_head=0 * m.tv_head), 0.0, 5.0)), np.asarray(m.tv_rate)
    )


def test_soft_cap_known_answers():
    t = jnp.asarray([0.0, 1.0, 10.0, 10.0 * np.e, 1e4])
    np.testing.assert_allclose(
        np.asarray(C.soft_cap(t, 10.0)), [0.0, 1.0, 10.0, 20.0, 10.0 * (1 + np.log(1e3))], rtol=1e-12
    )
    slope = jax.vmap(jax.grad(lambda x: C.soft_cap(x, 10.0)))(jnp.asarray([9.999, 10.001, 100.0]))
    np.testing.assert_allclose(np.asarray(slope), [1.0, 1 / 1.0001, 0.1], rtol=1e-6)
    np.testing.assert_array_equal(np.asarray(C.soft_cap(t, 0.0)), np.asarray(t))


def test_validation_order():
    assert C.better({"failures": 0, "total": 5.0}, {"failures": 1, "total": 1.0})
    assert not C.better({"failures": 0, "total": 2.0}, {"failures": 0, "total": 1.0})
    # with a chattering cap: feasible first, then the smaller excess, then the cost
    feas, over, far = (
        {"failures": 0, "total": t, "chatter": c} for t, c in ((3.0, 0.9), (1.0, 1.1), (0.5, 1.5))
    )
    assert C.better(feas, over, cap=1.0) and not C.better(over, feas, cap=1.0)
    assert C.better(over, far, cap=1.0)
    assert C.better(over, feas, cap=0.0)  # no cap: the cost alone


def test_selection_on_an_attack_takes_the_lowest_worst_case_within_the_cost_limit():
    row = lambda t, w, c=0.9, f=0: {"failures": f, "total": t, "chatter": c, "worst": w}  # noqa: E731
    # costlier but within the limit: the worst case decides
    assert C.better(row(1.05, 0.5), row(1.0, 1.0), limit=1.1)
    assert not C.better(row(1.2, 0.1), row(1.0, 1.0), limit=1.1)  # over the limit
    assert C.better(row(1.15, 0.9), row(1.2, 0.1), limit=1.1)  # then the smaller excess
    assert not C.better(row(1.0, 0.1, c=1.2), row(1.0, 1.0), cap=1.0, limit=1.1)  # chattering first
    assert not C.better(row(1.0, 0.1, f=1), row(1.0, 1.0), limit=1.1)  # failures before all
    assert C.better(row(9.0, 0.5), row(1.0, 1.0), limit=float("inf"))  # slack 0: no limit


def test_dual_step_known_answer():
    tc = tiny(cost={"w_chatter": 0.5, "chatter_cap": 1.0, "dual_rate": 2.0})
    assert C.dual_step(0.5, 1.25, tc) == pytest.approx(0.5 * np.exp(0.5))
    assert C.dual_step(0.5, 0.75, tc) == pytest.approx(0.5 * np.exp(-0.5))
    assert C.dual_step(0.5, 1e3, tc) == pytest.approx(50.0)  # at most 100 x w_chatter
    assert C.dual_step(0.5, float("nan"), tc) == pytest.approx(50.0)
    assert C.dual_step(0.5, 1.25, tiny()) == 0.5  # dual_rate 0: fixed weight
