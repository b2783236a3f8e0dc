import os
import sys
import tempfile
from pathlib import Path

import jax
import pytest

jax.config.update("jax_num_cpu_devices", 2)  # sharding tests need two devices on a CPU host
jax.config.update("jax_enable_x64", True)  # tests build float32 configs explicitly where needed
# the CLI's persistent compilation cache: one of this run's own (its subprocesses share it), not the
# user's, whose entries another jaxlib or an interrupted run may have left
os.environ.setdefault("JAXSMC_CACHE_DIR", tempfile.mkdtemp(prefix="jaxsmc-xla-"))
sys.path.insert(0, str(Path(__file__).parent))


@pytest.fixture(autouse=True)
def _no_persistent_cache_in_this_process(monkeypatch):
    """A CLI command run in this process (``main([...])``) keeps its compiled programs in memory:
    turning the persistent cache on here would leave it on for every later test of the session,
    which then serialises each of its executables (in a full run, one such write aborted the
    process in XLA). Subprocesses still use the run's cache."""
    import jaxsmc.batch.evaluate

    monkeypatch.setattr(jaxsmc.batch.evaluate, "enable_compilation_cache", lambda path=None: path)


@pytest.fixture
def paper_raw():
    import jaxsmc

    return jaxsmc.load("paper")
