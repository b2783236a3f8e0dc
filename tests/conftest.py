import os
import sys
import tempfile
from pathlib import Path

import jax
import pytest

jax.config.update("jax_num_cpu_devices", 2)  # sharding tests need two devices on a CPU host
jax.config.update("jax_enable_x64", True)  # tests build float32 configs explicitly where needed
# no persistent compilation cache in this process: JAX computes a cache key for every compile on
# CPU whenever the cache is enabled, and once a CLI command run here (main([...])) has set a cache
# directory every later compile of the session is serialised into it; in full runs one such write
# crashed the process inside XLA (signal 6, then 11). Subprocesses still use the run's cache.
jax.config.update("jax_enable_compilation_cache", False)
# the CLI's persistent compilation cache: one of this run's own (its subprocesses share it), not the
# user's, whose entries another jaxlib or an interrupted run may have left
os.environ.setdefault("JAXSMC_CACHE_DIR", tempfile.mkdtemp(prefix="jaxsmc-xla-"))
sys.path.insert(0, str(Path(__file__).parent))


@pytest.fixture
def paper_raw():
    import jaxsmc

    return jaxsmc.load("paper")
