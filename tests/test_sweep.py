"""tuning/sweep.py: the grid, each run's config, the Pareto front and the collected table."""

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parents[1] / "tuning"))
import sweep  # noqa: E402


def test_grid_and_run_config():
    pts = sweep.grid([0, 1], [0.1, 2.0], ["paper", "crazyflie"])
    assert len(pts) == 8 and pts[0]["name"] == "paper/seed0_w0.1" and pts[-1]["name"] == "crazyflie/seed1_w2"
    tc = sweep.run_config(pts[-1], quick=False)
    assert tc.base.preset == "crazyflie" and tc.scenarios.seed == 1
    assert tc.cost.w_chatter == 2.0 and tc.baseline.method == "none"
    # a preset with its own tuning config keeps its own family; the others get the default's
    assert tc.scenarios.family == sweep.base_config("crazyflie")["scenarios"]["family"]
    assert sweep.run_config(pts[0], quick=True).optim.steps == 4


def _row(preset, w, tracking, chatter):
    return {"preset": preset, "seed": 0, "w_chatter": w, "tracking": tracking, "chatter": chatter}


def test_pareto_front_is_per_preset():
    rows = [
        _row("a", 0.1, 0.5, 2.0),
        _row("a", 1.0, 0.8, 1.0),
        _row("a", 3.0, 0.9, 1.5),  # dominated by the second
        _row("a", 9.0, 0.8, 1.0),  # equal to the second: not dominated
        _row("b", 0.1, 2.0, 3.0),  # worse than all of a, alone in b
        _row("b", 1.0, None, None),  # every scenario diverged
    ]
    assert sweep.pareto(rows) == [True, True, False, True, True, False]


def test_collect_reads_the_finished_runs(tmp_path):
    pts = sweep.grid([0], [0.1, 2.0], ["paper"])
    run = tmp_path / pts[1]["name"] / "run"
    run.mkdir(parents=True)
    m = lambda v: {"mean": v, "p95": v}  # noqa: E731
    heldout = {
        "paper": {},
        sweep.TUNED: {
            "tracking": m(0.7),
            "tracking_itae": m(0.6),
            "tracking_ise": m(0.5),
            "chatter": m(1.3),
            "failure_rate": 0.0,
        },
    }
    (run / "heldout.json").write_text(json.dumps(heldout))
    (rows,) = [sweep.collect(pts, tmp_path)]
    assert rows == [
        {
            "preset": "paper",
            "seed": 0,
            "w_chatter": 2.0,
            "tracking": 0.7,
            "tracking_itae": 0.6,
            "tracking_ise": 0.5,
            "chatter": 1.3,
            "failure_rate": 0.0,
        }
    ]
    md = sweep.markdown(rows, sweep.pareto(rows), "ITAE")
    assert "| paper | 0 | 2 * | 0.700 | 0.600 | 0.500 | 1.300 | 0.0% |" in md
