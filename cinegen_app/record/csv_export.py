"""`cinegen export FILE.mcap --csv OUT.csv`: the commanded joints as CSV, in GUI units.

One row per commanded sample. Columns: ``time_s`` (seconds since the first sample of the
recording), then per robot and joint ``<robot>/<joint> [deg]`` for a revolute joint and
``[mm]`` for a prismatic one. Comment lines starting with ``#`` above the header name the
file, the units and the recording start (Unix time, s). With several robots the rows are
merged on time; a robot without a sample at that instant leaves its cells empty.

When a robot's measured channel carries telemetry, its columns follow, at the measured
samples' times: ``<robot>/<joint> effort [N·m]`` (``[N]`` prismatic), ``<robot>/<joint>
temperature [°C]``, ``<robot>/<joint> <field> [<unit>]`` for each named field, and
``<robot> latency [ms]`` (the link's median round trip).
"""

from __future__ import annotations

import csv
import math
import os
from pathlib import Path

import numpy as np

from .reader import Recording, open_recording

SCALE = {"revolute": (180.0 / math.pi, "deg"), "prismatic": (1000.0, "mm")}


def joint_kinds(rec: Recording, robot_topic: str) -> dict[str, str]:
    """Joint name -> kind: from the channel metadata, else from the attached robot text."""
    for name, src in rec.robots.items():
        from .channels import topic_part
        if topic_part(name) != robot_topic:
            continue
        if src.joint_kinds:
            return dict(src.joint_kinds)
        try:
            from .recorder import joint_names_and_kinds
            doc = rec.load_document(name)
            robot = doc.robots.get(name) or next(iter(doc.robots.values()))
            return joint_names_and_kinds(robot)[1]
        except Exception:
            return {}
    return {}


def export_csv(mcap_path: str | os.PathLike, csv_path: str | os.PathLike) -> int:
    """Write the CSV; return the number of data rows. Unknown joint kinds stay in SI (rad/m)."""
    rec = open_recording(mcap_path)
    series = {robot: s for (robot, kind), s in sorted(rec.joints.items()) if kind == "commanded"}
    if not series:
        raise ValueError(f"{mcap_path}: no commanded joint samples")
    # telemetry: the measured channels that carry it, under keys "<robot> measured"
    for (robot, kind), s in sorted(rec.joints.items()):
        if kind == "measured" and len(s) and (s.series or s.latency is not None):
            series[f"{robot} measured"] = s
    t0 = min(float(s.t[0]) for s in series.values() if len(s))
    columns: list[tuple[str, object, float]] = []  # (series key, joint index | (name, index) | "latency", scale)
    header = ["time_s"]
    for key, s in series.items():
        robot = key.split(" ")[0]
        kinds = joint_kinds(rec, robot)
        if key.endswith(" measured"):
            for what, arr in s.series.items():
                for j, name in enumerate(s.names):
                    if what == "effort":
                        unit = "N" if kinds.get(name) == "prismatic" else "N·m"
                    elif what == "temperature":
                        unit = "°C"
                    else:
                        unit = s.units.get(what, "")
                    header.append(f"{robot}/{name} {what} [{unit}]" if unit else f"{robot}/{name} {what}")
                    columns.append((key, (what, j), 1.0))
            if s.latency is not None:
                header.append(f"{robot} latency [ms]")
                columns.append((key, "latency", 1000.0))
            continue
        for j, name in enumerate(s.names):
            scale, unit = SCALE.get(kinds.get(name, ""), (1.0, "rad or m"))
            header.append(f"{robot}/{name} [{unit}]")
            columns.append((key, j, scale))
    times = np.unique(np.concatenate([s.t for s in series.values()]))
    lookup = {robot: {float(t): k for k, t in enumerate(s.t)} for robot, s in series.items()}
    rows = 0
    with open(csv_path, "w", newline="") as f:
        f.write(f"# CINEGEN commanded joints from {Path(mcap_path).name}\n")
        f.write("# units: time_s in seconds from the first sample; revolute joints in deg, prismatic in mm\n")
        f.write(f"# recording start: {t0:.9f} s (Unix time)\n")
        if rec.truncated:
            f.write(f"# the recording is truncated: {rec.problem}\n")
        w = csv.writer(f)
        w.writerow(header)
        for t in times:
            row = [f"{t - t0:.6f}"]
            for robot, j, scale in columns:
                k = lookup[robot].get(float(t))
                s = series[robot]
                if k is None:
                    v = np.nan
                elif j == "latency":
                    v = s.latency[k]
                elif isinstance(j, tuple):
                    v = s.series[j[0]][k, j[1]]
                else:
                    v = s.position[k, j]
                row.append("" if not np.isfinite(v) else repr(float(v * scale)))
            w.writerow(row)
            rows += 1
    return rows
