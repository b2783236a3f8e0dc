import sys
from pathlib import Path

import jax
import pytest

jax.config.update("jax_num_cpu_devices", 2)  # sharding tests need two devices on a CPU host
jax.config.update("jax_enable_x64", True)  # tests build float32 configs explicitly where needed
sys.path.insert(0, str(Path(__file__).parent))


@pytest.fixture
def paper_raw():
    import jaxsmc

    return jaxsmc.load("paper")
