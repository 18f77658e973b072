"""Text and unit formatting of the GUI panels (pure functions, no viser).

Units in the GUI: mm and degrees (the model and the engine are SI).
"""

from __future__ import annotations

import math

#: Singularity bar thresholds, as a fraction of the smallest singular value at home.
AMBER_FRACTION = 0.3
RED_FRACTION = 0.1


def joint_unit(kind: str) -> str:
    return "mm" if kind == "prismatic" else "deg"


def to_display(kind: str, value: float) -> float:
    """SI joint value (rad or m) -> GUI value (deg or mm)."""
    return float(value) * (1000.0 if kind == "prismatic" else 180.0 / math.pi)


def from_display(kind: str, value: float) -> float:
    """GUI value (deg or mm) -> SI (rad or m)."""
    return float(value) / (1000.0 if kind == "prismatic" else 180.0 / math.pi)


def slider_range(kind: str, limits, extent_m: float) -> tuple[float, float]:
    """Slider bounds in display units: the joint limits, else ±180 deg or ±robot size."""
    if limits is not None:
        lo, hi = float(limits[0]), float(limits[1])
        if math.isfinite(lo) and math.isfinite(hi) and hi > lo:
            return to_display(kind, lo), to_display(kind, hi)
    if kind == "prismatic":
        span = max(1.0, 1000.0 * float(extent_m))
        return -span, span
    return -180.0, 180.0


def singularity_level(sigma_min: float | None, sigma_ref: float | None) -> tuple[float, str]:
    """(bar value 0-100, colour) for the smallest singular value relative to home."""
    if sigma_min is None or not math.isfinite(sigma_min):
        return 0.0, "gray"
    ref = sigma_ref if sigma_ref and sigma_ref > 0 else 1.0
    frac = max(0.0, min(1.0, sigma_min / ref))
    if frac < RED_FRACTION:
        color = "red"
    elif frac < AMBER_FRACTION:
        color = "orange"
    else:
        color = "green"
    return 100.0 * frac, color


def joint_label(link) -> str:
    """How the Joints table names a joint: its name (`Link.joint_name`, the URDF joint's or a
    RAFF link's `name`) when it has one, else its node id."""
    return link.joint_name if link.name else str(link.id)


def slider_label(link, prefix: str = "") -> str:
    """The label of a joint's slider: `prefix` and the joint's name, or "joint <id>" without one."""
    return f"{prefix}{link.joint_name}" if link.name else f"{prefix}joint {link.id}"


def joint_rows(robot, joints, q, locks=()) -> list[tuple[str, str, float, bool, bool]]:
    """The Joints table rows of `robot`: (label, kind, SI value, actuated, locked) for each joint
    id of `joints` (the q order), its value `q[i]`."""
    return [(joint_label(robot.links[jid]), robot.links[jid].joint, float(q[i]), bool(robot.links[jid].actuated),
             jid in locks) for i, jid in enumerate(joints)]


def joint_table(rows: list[tuple[int | str, str, float, bool, bool]]) -> str:
    """Markdown table of (label, kind, SI value, actuated, locked) rows (`joint_rows`)."""
    out = ["| joint | type | value | |", "|---:|:---|---:|:---|"]
    for jid, kind, value, actuated, locked in rows:
        flags = []
        if actuated:
            flags.append("motor")
        if locked:
            flags.append("**locked**")
        out.append(f"| {jid} | {kind} | {to_display(kind, value):.2f} {joint_unit(kind)} | {' '.join(flags)} |")
    return "\n".join(out)


def stats_markdown(stats) -> str:
    """The engine line of the status panel (`stats`: an `engine.EngineStats`). The warm-up
    step is not in the statistics (the engine drops it) and missed deadlines are counted from
    one second after start, with the share missed by short ticks that woke late."""
    n_ticks, n_steps = int(stats.tick_count), int(stats.solve_count)
    head = (f"**Engine** {stats.rate_hz:.0f} / {stats.target_rate_hz:.0f} Hz"
            f" · tick median {stats.step_median_us:.0f} µs · p99 {stats.step_p99_us:.0f} µs"
            f" over the last {n_ticks} ticks")
    if not getattr(stats, "compiled", True):
        head += " · **solver not compiled yet: plain Python meanwhile**"
    rate_now = float(getattr(stats, "rate_now_hz", 0.0) or 0.0)
    if 0.0 < rate_now < stats.target_rate_hz - 0.5:
        head += (f"\n\n**cannot hold {stats.target_rate_hz:.0f} Hz on this machine: running at "
                 f"{rate_now:.0f} Hz**")
    if n_steps:
        solve = (f"solver step median {stats.solve_median_us:.0f} µs · p99 "
                 f"{stats.solve_p99_us:.0f} µs over the last {n_steps} steps")
        if stats.idle:
            solve += " · now idle (nothing to solve)"
    else:
        solve = "solver idle (no step since start)"
    rate = float(getattr(stats, "missed_rate", 0.0) or 0.0)
    late = float(getattr(stats, "missed_late_rate", 0.0) or 0.0)
    why = f", {late * 100:.2f} % by short ticks that woke late" if rate > 0 else ""
    tail = (f"missed deadlines {rate * 100:.2f} % of ticks (last {n_ticks}{why}) · {stats.missed} since start"
            f" · errors {stats.errors}")
    out = f"{head}\n\n{solve}\n\n{tail}"
    if stats.last_error:
        out += f"\n\nlast error: `{str(stats.last_error)[:200]}`"
    return out


def device_markdown(label: str, info) -> str:
    """One serial device's status line: `info` is `SerialDeviceSensor.info()` (a SensorInfo).

    `**sensor 2** spaceball on /dev/ttyUSB0: **ok** · Spaceball 4000 FLX · packets 120 · bad
    bytes 0`, plus the last error while it is not "ok"."""
    x = dict(getattr(info, "extra", {}) or {})
    status = getattr(info, "status", "?")
    parts = [f"**{label}** {getattr(info, 'device', '?')} on `{x.get('port', '?')}`: **{status}**",
             f"model {x.get('model') or 'unknown'}",
             f"packets {x.get('packets', 0)}",
             f"bad bytes {x.get('bad_bytes', 0)} (bad packets {x.get('bad_packets', 0)})",
             f"frame {x.get('frame', '?')} · mode {x.get('mode', '?')}"]
    out = " · ".join(parts)
    err = x.get("last_error")
    if err and status != "ok":
        out += f"\n\nlast error: `{str(err)[:160]}`"
    bad = x.get("last_problem")
    if bad:
        out += f"\n\nlast bad input: `{str(bad)[:160]}`"
    return out


def fmt_mm(x: float | None) -> str:
    if x is None or not math.isfinite(x):
        return "–"
    return f"{1000.0 * x:.3f} mm"


def fmt_deg(x: float | None) -> str:
    """An angle in rad shown in degrees."""
    if x is None or not math.isfinite(x):
        return "–"
    return f"{math.degrees(x):.3f} deg"
