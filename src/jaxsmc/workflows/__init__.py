"""The jobs behind the command line, callable from Python: each takes validated inputs (a raw
config or tuning config, paths, options), writes its files and returns a small dict of what it
found and wrote. :mod:`~jaxsmc.workflows.experiment` holds the single runs and tables they share."""

from . import experiment
from .attack_job import AttackStopped, run_attack, run_replay_scenario
from .batch_eval import EvaluationInterrupted, read_manifest, run_evaluate
from .single import run_compare, run_replay, run_simulate
from .throughput import run_bench
from .tune_job import run_tune

__all__ = [
    "AttackStopped",
    "EvaluationInterrupted",
    "experiment",
    "read_manifest",
    "run_bench",
    "run_compare",
    "run_attack",
    "run_evaluate",
    "run_replay",
    "run_replay_scenario",
    "run_simulate",
    "run_tune",
]
