"""RAFF parse speed: the library robots, a 10 MB file with long comments and many mesh files, 2 MB of
dense links, and errors in huge files (found without parsing the rest). Prints a table, asserts nothing.

    .venv/bin/python benchmarks/raff_bench.py [--quick]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from cinegen_app import RaffError, parse_raff  # noqa: E402


def big_commented(size: int) -> str:
    """A robot with long comments and 40 mesh files per link (what a big real file looks like)."""
    link = ('  /* ' + "x" * 2000 + ' */\n  link {i} {{ pred {p} parameters {{ d 100 alpha 90 }} '
            'filename {{ ' + '"mesh_part.stl" ' * 40 + '}} }}\n')
    parts, n, i = ["RAFF big\nrobot a {\n"], 0, 1
    while n < size:
        s = link.format(i=i, p=i - 1)
        parts.append(s)
        n += len(s)
        i += 1
    parts.append("}\n")
    return "".join(parts)


def dense(robots: int) -> str:
    """`robots` robots of 100 links each, every link with parameters, type, pred and limits."""
    block = "".join(f"link {i} {{ parameters {{ theta 10.5 d 150.0 alpha 90.0 }} type 2 pred {i - 1} "
                    f"limits {{ -85.0 80.0 }} }}\n" for i in range(1, 101))
    return "RAFF big\n" + "".join(f"robot r{k} {{\n{block}}}\n" for k in range(robots))


def timed(text: str, repeat: int) -> float:
    """Median wall time of parse_raff(text), in seconds (an error counts as the end of the parse)."""
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        try:
            parse_raff(text, base_dir="/nonexistent-dir")
        except RaffError:
            pass
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def run(quick: bool = False) -> str:
    repeat = 1 if quick else 3
    cases = []
    for path in sorted((REPO / "robots").glob("*.raff")):
        cases.append((f"robots/{path.name}", path.read_text(encoding="utf-8"), 5 if quick else 20))
    cases += [
        ("10 MB, comments + mesh files", big_commented(10_000_000), repeat),
        ("2 MB dense links (215 x 100)", dense(215), repeat),
        ("10 MB of '@' (error at 1:8)", "RAFF t " + "@" * 10_000_000, repeat),
        ("10 MB, error after 1 link", "RAFF t robot a { link 1 { pred 0 } " + "x " * 5_000_000, repeat),
    ]
    parse_raff("RAFF warm robot a { link 1 { pred 0 } }")  # build the grammar once
    rows = [f"{'input':<34} {'size':>10} {'median':>10} {'MB/s':>8}"]
    for name, text, n in cases:
        dt = timed(text, n)
        mb = len(text) / 1e6
        rows.append(f"{name:<34} {len(text):>10,} {dt * 1e3:>8.1f} ms {mb / dt:>8.2f}")
    return "\n".join(rows)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    print(run(quick=ap.parse_args().quick))
