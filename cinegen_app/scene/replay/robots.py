"""Replay onto a robot: the replayed commanded joints through a `RobotLink` (shaper, Enable motion, Stop).

`cinegen replay FILE.mcap --driver sim|zenoh ...` builds one `ReplayRobot` per recorded robot:
a `RobotLink` over the rebuilt robot's joints, the measured robot drawn as a translucent ghost
under `/robots/<robot>/measured`, and one set of GUI controls for all of them
(`ReplayRobotPanel`: the **Enable motion** checkbox, the **Stop** button and a status line per
robot), exactly as in live teleoperation: the timeline only ever calls `link.set_target(q)`, so
a scrub or a jump becomes a limited transition of the command, never a step.
"""

from __future__ import annotations

import logging

import numpy as np

log = logging.getLogger(__name__)

#: opacity of the measured robot's ghost
GHOST_OPACITY = 0.4


class ReplayError(ValueError):
    """The recording cannot be streamed onto the rebuilt robot (joint names do not match)."""


def joint_columns(robot_name: str, recorded: list[str], robot_joints: list[str]) -> dict[str, int]:
    """Recorded joint name -> column of the robot's q; a recorded joint the robot lacks is an error."""
    index = {n: c for c, n in enumerate(robot_joints)}
    missing = [n for n in recorded if n not in index]
    if missing:
        raise ReplayError(f"robot {robot_name}: recorded joint(s) {', '.join(missing)} not in the rebuilt robot "
                          f"(its joints: {', '.join(robot_joints) or 'none'})")
    return {n: index[n] for n in recorded}


class ReplayRobot:
    """One recorded robot streamed onto a robot link; the link's measured q drawn as a ghost."""

    def __init__(self, server, name: str, drawing, series, args, on_event=None):
        from ...robot.factory import make_link
        from ...robot.limits import joint_limits
        from ...record.channels import topic_part
        from .drawings import RobotDrawing

        self.name = name
        self.drawing = drawing
        self.series = series
        kin = drawing.kin
        self.limits = joint_limits(drawing.robot, kin)
        recorded = list(series.names) if series is not None else []
        self.columns = joint_columns(name, recorded, self.limits.names)
        self._cols = np.array([self.columns[n] for n in recorded], dtype=int)
        self.link = make_link(args, name, self.limits, initial=drawing.home.copy(),
                              on_event=lambda kind, detail: on_event(self, kind, detail) if on_event else None)
        self.ghost = RobotDrawing(server, drawing.robot, f"/robots/{topic_part(name)}/measured",
                                  opacity=GHOST_OPACITY, kin=kin, radius=drawing.radius, extent=drawing.extent)
        self.targets_set = 0

    def start(self) -> None:
        self.link.start()

    def target_at(self, time_s: float) -> np.ndarray | None:
        """The recorded commanded q at `time_s` in the robot's joint order; joints without a
        finite recorded value keep the measured value (else home): they are never driven home."""
        from .drawings import sample_index

        s = self.series
        if s is None or not len(s):
            return None
        m = self.link.status().measured
        q = self.drawing.home.copy() if m is None else np.asarray(m, dtype=float).copy()
        row = s.position[sample_index(s.t, time_s)]
        ok = np.isfinite(row)
        q[self._cols[ok]] = row[ok]
        return q

    def follow(self, time_s: float) -> None:
        """The timeline moved (playing, scrubbed, jumped): the new target, through the shaper."""
        q = self.target_at(time_s)
        if q is not None:
            self.link.set_target(q)
            self.targets_set += 1

    def draw_measured(self) -> None:
        m = self.link.status().measured
        if m is not None:
            self.ghost.set_q(np.asarray(m, dtype=float))

    def status_line(self) -> str:
        st = self.link.status()
        lim = self.limits
        err = st.tracking_error
        if st.worst_joint and st.worst_joint in lim.names:
            j = lim.names.index(st.worst_joint)
            err_txt = f"{err * 1000:.1f} mm" if not lim.revolute[j] else f"{np.degrees(err):.2f} deg"
            err_txt += f" ({st.worst_joint})"
        else:
            err_txt = "-"
        state = "enabled" if st.enabled else ("stopped" if st.stopped else "holding")
        return (f"**{self.name}**: {st.driver} link **{st.link}**, {state}, tracking error {err_txt}, "
                f"{st.command_rate:.0f} Hz")

    def stop_and_close(self) -> None:
        self.link.stop_and_close()


class ReplayRobotPanel:
    """The GUI controls of replay onto a robot: Enable motion (off at start), Stop, status lines."""

    def __init__(self, server, robots: list[ReplayRobot], on_stop=None):
        self.robots = robots
        self.on_stop = on_stop  # called after Stop (the replay pauses its timeline)
        g = server.gui
        self.folder = g.add_folder("Robot")
        with self.folder:
            self.enable_box = g.add_checkbox("Enable motion", initial_value=False)
            self.stop_button = g.add_button("Stop")
            self.status_md = g.add_markdown("")
        self._setting = False
        self.message = ""

        @self.enable_box.on_update
        def _(_e) -> None:
            if not self._setting:
                self.set_enabled(bool(self.enable_box.value))

        @self.stop_button.on_click
        def _(_e) -> None:
            self.stop()

    def _show_enabled(self, on: bool) -> None:
        if bool(self.enable_box.value) != on:
            self._setting = True
            try:
                self.enable_box.value = on
            finally:
                self._setting = False

    def set_enabled(self, on: bool) -> bool:
        """Enable motion on (every robot link, refused unless all links are up) or off."""
        if not on:
            for r in self.robots:
                r.link.disable("Enable motion off")
            self._show_enabled(False)
            return True
        ok = all(r.link.enable(True) for r in self.robots)
        if not ok:
            for r in self.robots:
                r.link.disable("refused")
            self.message = "cannot enable motion: " + ", ".join(
                f"{r.name} link {r.link.link}" for r in self.robots if r.link.link != "ok")
        else:
            self.message = ""
        self._show_enabled(ok)
        return ok

    def stop(self) -> None:
        """Stop: every command decelerates to standstill within its limits, latched; Enable off."""
        for r in self.robots:
            r.link.stop()
        self._show_enabled(False)
        if self.on_stop is not None:
            self.on_stop()

    def on_event(self, robot: ReplayRobot, kind: str, detail: str) -> None:
        """A link event (from the link's thread): a link that disabled itself unticks the box."""
        if kind in ("disabled", "stopped", "link lost"):
            if not any(r.link.enabled for r in self.robots):
                self._show_enabled(False)
        if kind in ("link lost", "refused", "tracking error", "limit", "error"):
            self.message = f"{robot.name}: {kind}" + (f" ({detail})" if detail else "")

    def refresh(self) -> None:
        """Ghosts and status lines (the replay's loop calls this about 30 times a second)."""
        lines = []
        for r in self.robots:
            r.draw_measured()
            lines.append(r.status_line())
        if self.message:
            lines.append(self.message)
        self.status_md.content = "\n\n".join(lines)
