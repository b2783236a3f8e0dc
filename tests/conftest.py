import gc
import os
import sys
import tempfile
from pathlib import Path

import jax
import pytest

jax.config.update("jax_num_cpu_devices", 2)  # sharding tests need two devices on a CPU host
jax.config.update("jax_enable_x64", True)  # tests build float32 configs explicitly where needed
# no persistent compilation cache in this process: once a CLI command run here (main([...]), also
# from module-scoped fixtures) set a cache directory, every later compile of the session would be
# serialised into it, for programs no later run reuses. Subprocesses still use the run's cache.
jax.config.update("jax_enable_compilation_cache", False)
# the CLI's persistent compilation cache: one of this run's own (its subprocesses share it), not the
# user's, whose entries another jaxlib or an interrupted run may have left
os.environ.setdefault("JAXSMC_CACHE_DIR", tempfile.mkdtemp(prefix="jaxsmc-xla-"))
sys.path.insert(0, str(Path(__file__).parent))


def _free():
    jax.clear_caches()
    gc.collect()


def _mappings() -> int:
    try:
        with open("/proc/self/maps", "rb") as f:
            return sum(1 for _ in f)
    except OSError:  # not Linux
        return 0


@pytest.fixture(autouse=True)
def _free_compiled_programs_when_many():
    """Drop JAX's compiled programs once this process's memory mappings pass about half the
    kernel's limit. Every CPU executable holds mappings of its own, and a whole run's programs
    kept alive exhaust the per-process limit (vm.max_map_count, 65530 here: about 100 new
    mappings a second while tests compile), after which an XLA compile aborts the process. Below
    the threshold the programs stay: later test files reuse them (the presets' rollouts)."""
    yield
    if _mappings() > 30000:
        _free()


@pytest.fixture
def paper_raw():
    import jaxsmc

    return jaxsmc.load("paper")
