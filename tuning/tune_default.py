"""The default gain tuning: ASTITSMC on the mixed disturbance family (same as `jaxsmc tune`)."""

import sys
from pathlib import Path

import _common

if __name__ == "__main__":
    tc = _common.load()
    if "--quick" in sys.argv:
        tc = _common.quick(tc)
    run = _common.tune(tc, Path("runs/tune_default"))
    print((run / "report.md").read_text())
