"""Run every ``bench_*.py`` in this folder, one after the other (``make bench``)."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

here = Path(__file__).parent
failed = []
start = time.perf_counter()
for script in sorted(here.glob("bench_*.py")):
    print(f"\n=== {script.name}", flush=True)
    t0 = time.perf_counter()
    if subprocess.run([sys.executable, str(script)]).returncode:
        failed.append(script.name)
    print(f"=== {script.name}: {time.perf_counter() - t0:.0f} s", flush=True)
print(f"\nall benchmarks: {time.perf_counter() - start:.0f} s")
sys.exit(f"failed: {', '.join(failed)}" if failed else 0)
