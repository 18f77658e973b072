"""`cinegen replay`: the recorded telemetry of each measured robot at the replay time, as a table.

`telemetry_markdown(rec, names, time_s)`: per robot whose `/<robot>/joints/measured` carries
telemetry (effort, temperature, named fields, latency: recording.md), one row per joint with
the values of the sample at `time_s` (the last one at or before it) and their units.
"""

from __future__ import annotations

import numpy as np

from ...record.channels import topic_part

UNITS = {"effort": "N·m / N", "temperature": "°C"}


def telemetry_markdown(rec, names, time_s: float) -> str:
    """The table text ("" when no robot's measured channel has telemetry)."""
    out = []
    for name in names:
        s = rec.series(name, "measured")
        if s is None or not len(s) or (not s.series and s.latency is None):
            continue
        k = int(np.searchsorted(s.t, time_s, side="right")) - 1
        if k < 0:
            out.append(f"**{topic_part(name)} telemetry**: none yet")
            continue
        keys = list(s.series)
        head = "| joint | " + " | ".join(f"{key} ({UNITS.get(key) or s.units.get(key, '')})".replace(" ()", "")
                                         for key in keys) + " |"
        rows = [head, "|---" * (len(keys) + 1) + "|"]
        for j, joint in enumerate(s.names):
            vals = [s.series[key][k, j] for key in keys]
            rows.append(f"| {joint} | " + " | ".join("–" if not np.isfinite(v) else f"{v:.3g}" for v in vals) + " |")
        lat = "" if s.latency is None or not np.isfinite(s.latency[k]) else f" · latency {s.latency[k] * 1000:.0f} ms"
        out.append(f"**{topic_part(name)} telemetry** at {s.t[k] - rec.start:.2f} s{lat}\n\n" + "\n".join(rows))
    return "\n\n".join(out)
