"""Wall time of the commands users run first: ``dipcontrol run`` (without plots) and ``compare``.

Targets: ``run --no-plots --no-animation --no-report`` < 3 s, ``compare`` < 10 s, the whole
default ``run`` (animation and report included) < 15 s. Baseline: ``dipcontrol --version``
(interpreter start-up and import), measured in the same run.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time


def wall(args: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "dipcontrol", *args], check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main() -> None:
    base = wall(["--version"])
    print(f"baseline: dipcontrol --version {base:.2f} s")
    with tempfile.TemporaryDirectory() as tmp:
        rows = [
            (
                "run (no plots, animation, report)",
                ["run", "--no-plots", "--no-animation", "--no-report", "--out", f"{tmp}/a"],
                3.0,
            ),
            ("compare", ["compare"], 10.0),
            ("run (everything)", ["run", "--out", f"{tmp}/b"], 15.0),
        ]
        for label, args, target in rows:
            try:
                t = wall(args)
            except subprocess.CalledProcessError as exc:
                print(f"{label}: failed ({exc.returncode})")
                continue
            print(f"{label}: {t:.2f} s (target < {target:g} s; x{t / base:.1f} the baseline)")


if __name__ == "__main__":
    main()
