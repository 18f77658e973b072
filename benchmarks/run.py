"""`make bench`: run every benchmark module in BENCHES and print their tables.

Each module in BENCHES provides ``run(quick: bool = False) -> str`` returning its printed table
(it may also print progress to stderr). Add a bench by appending its module name here.

    .venv/bin/python benchmarks/run.py [--quick] [name ...]
"""

from __future__ import annotations

import argparse
import importlib
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))

#: Benchmark modules (in benchmarks/), run in this order.
BENCHES = ["machine_bench", "compile_bench", "startup_bench", "kinematics_bench", "engine_bench", "process_bench", "roundtrip_bench", "roundtrip_stages", "record_bench", "urdf_bench",
           "robot_bench", "collision_bench", "memory_bench"]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*", help=f"benches to run (default all: {', '.join(BENCHES)})")
    ap.add_argument("--quick", action="store_true", help="fewer repetitions")
    args = ap.parse_args(argv)
    names = args.names or BENCHES
    status = 0
    for name in names:
        t0 = time.perf_counter()
        try:
            module = importlib.import_module(name)
            table = module.run(quick=args.quick)
        except Exception as exc:  # one failing bench must not hide the others
            print(f"== {name}: FAILED: {type(exc).__name__}: {exc}", flush=True)
            status = 1
            continue
        print(f"== {name} ({time.perf_counter() - t0:.1f} s)")
        print(table, flush=True)
    return status


if __name__ == "__main__":
    sys.exit(main())
