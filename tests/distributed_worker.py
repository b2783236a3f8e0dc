"""One process of the distributed gradient test: the value and gradient of ``jaxsmc bench``'s
cost (:func:`jaxsmc.batch.bench._paper_cost`, reverse mode with checkpointing) on ``N``
paper-family scenarios over every device of the run, written by process 0 as JSON.

    python tests/distributed_worker.py OUT.json N T

Run alone it is one process over its ``JAX_NUM_CPU_DEVICES`` devices; with ``JAX_NUM_PROCESSES``,
``JAX_PROCESS_ID`` and ``JAX_COORDINATOR_ADDRESS`` set it is one process of a distributed run.
"""

import json
import os
import sys

import jax
import numpy as np

from jaxsmc.batch import evaluate as E
from jaxsmc.batch import families
from jaxsmc.batch import scenarios as S
from jaxsmc.batch.bench import _paper_cost
from jaxsmc.distributed import is_writer, resolve, start
from jaxsmc.io import atomic_write
from jaxsmc.sim.built import build
from jaxsmc.sim.config import load

if __name__ == "__main__":
    out, n, T = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
    E.configure_cpu_devices()
    if "JAX_NUM_PROCESSES" in os.environ:
        start(resolve(timeout=60))
    cfg = build(load("paper", overrides=[f"sim.T={T}"]), np.float32)
    sc = S.sample(S.split_key(0, "test"), families.load_spec("paper"), n)
    vg = E.make_value_and_grad(cfg, sc, jax.devices(), _paper_cost)
    value, grad = vg(cfg, sc)
    leaves = {
        jax.tree_util.keystr(k): np.asarray(v).tolist() for k, v in jax.tree_util.tree_leaves_with_path(grad)
    }
    if is_writer():
        atomic_write(
            out,
            json.dumps(
                {
                    "processes": jax.process_count(),
                    "devices": len(jax.devices()),
                    "value": float(value),
                    "grad": leaves,
                }
            ),
        )
