"""Summary statistics of a batch (jaxsmc.batch.summary): failures counted and listed, statistics
over the scenarios that did not diverge only."""

import jax
import numpy as np
import pytest

import jaxsmc
from jaxsmc.batch import evaluate as E
from jaxsmc.batch import families
from jaxsmc.batch import summary as SM
from jaxsmc.sim.metrics import ERROR_CHANNELS, Metrics


def _cfg(T=0.5, surface=None):
    return jaxsmc.build(jaxsmc.load("paper", overrides=[f"sim.T={T}"], surface=surface), np.float64)


def test_divergence_is_counted_and_excluded():
    """Offsets on the preset's already large initial attitude make some ITSMC scenarios diverge:
    they are counted, listed and enter no statistic."""
    cfg = _cfg(T=1.0)
    spec = families.validate_spec({"paper": {}, "initial": {}})
    sc, met = E.evaluate(cfg, spec, n=32, devices=jax.devices()[:2], chunk=32)
    div = np.asarray(met.diverged)
    assert 0 < div.sum() < div.size
    s = SM.summarize(met, np.asarray(sc.index), np.asarray(sc.seed))
    assert s["n_diverged"] == int(div.sum()) and s["failure_rate"] == pytest.approx(div.mean())
    assert [d["index"] for d in s["diverged"]] == np.flatnonzero(div).tolist()
    assert all(0 < d["t_div"] < 1.0 for d in s["diverged"])
    ok = ~div
    rmse_x = np.asarray(met.rmse)[0][ok]
    assert s["metrics"]["rmse.x"]["mean"] == pytest.approx(float(np.mean(rmse_x)))
    assert s["metrics"]["rmse.x"]["n"] == int(ok.sum())
    for st in s["metrics"].values():
        assert st["mean"] is None or np.isfinite(st["mean"])


def _synthetic():
    """Four scenarios, the second diverged at 0.5 s; channel x converged in scenarios 0, 1, 3."""
    B = 4
    per_error = {
        f: np.arange(6 * B, dtype=float).reshape(6, B) + 1.0
        for f in ("rmse", "ise", "iae", "itae", "peak_e", "conv_time", "zeta1_end")
    }
    per_input = {f: np.ones((4, B)) for f in ("tv_rate", "tv_head", "hf_share", "effort", "peak_U")}
    converged = np.ones((6, B), bool)
    converged[0, 2] = False
    return Metrics(
        **per_error,
        **per_input,
        converged=converged,
        diverged=np.array([False, True, False, False]),
        t_div=np.array([np.inf, 0.5, np.inf, np.inf]),
        sat_share=np.array([[0.0, 0.5, 0.25, 0.0]]),
    )


def test_summary_of_a_synthetic_batch_has_known_statistics():
    m = _synthetic()
    s = SM.summarize(m, index=np.array([10, 11, 12, 13]), seed=np.array([7, 8, 9, 6]))
    assert (s["n"], s["n_diverged"], s["failure_rate"]) == (4, 1, 0.25)
    assert s["diverged"] == [{"index": 11, "seed": 8, "t_div": 0.5}]
    rx = s["metrics"]["rmse.x"]  # rmse.x = 1, 2, 3, 4: scenario 1 (2.0) is left out
    assert rx["n"] == 3 and rx["mean"] == pytest.approx(8 / 3) and rx["worst"] == 4.0
    assert rx["p50"] == 3.0
    ct = s["metrics"]["conv_time.x"]  # and scenario 2 did not converge on x
    assert ct["n"] == 2 and ct["mean"] == 2.5
    assert s["converged_share"]["x"] == pytest.approx(2 / 3) and s["converged_share"]["y"] == 1.0
    cols = SM.columns(m)
    np.testing.assert_allclose(cols["rmse.position"], np.sqrt(np.sum(np.asarray(m.rmse)[:3] ** 2, axis=0)))
    rows = SM.to_csv(cols).splitlines()
    assert len(rows) == 5 and rows[0].split(",")[:2] == ["diverged", "t_div"]
    assert rows[1].split(",")[:2] == ["0", ""] and rows[2].split(",")[:2] == ["1", "0.5"]
    md = SM.to_markdown(s)
    assert "4 scenarios, 1 diverged (failure rate 25.00%)" in md and "| 11 | 8 | 0.500 |" in md


def test_a_controller_without_adaptive_gains_has_no_zeta1_columns():
    m = _synthetic()
    assert "zeta1_end.x" in SM.columns(m)
    cols = SM.columns(m._replace(zeta1_end=None))
    assert not [c for c in cols if c.startswith("zeta1_end")]
    assert set(SM.columns(m)) - set(cols) == {f"zeta1_end.{ch}" for ch in ERROR_CHANNELS}
