"""The "Devices" GUI folder: per serial sensor its status, its motion frame and its two gains."""

from __future__ import annotations

import math
import viser

from . import formatting
from .base import DEVICE_RATE_HZ, Panel, _remove_all

#: Motion frames of a serial device: robot base, the link, the browser view.
FRAMES = ["world", "link", "camera"]


def device_text(label: str, sen) -> str:
    info = sen.info() if hasattr(sen, "info") else None
    if info is None:
        return f"**{label}**: {getattr(sen, 'status', '?')}"
    return formatting.device_markdown(label, info)


class DevicesPanel(Panel):
    """Status (refreshed at DEVICE_RATE_HZ), frame and gains (speeds at the device's full
    scale) of every serial sensor; the folder is hidden when there is none."""

    rate_hz = DEVICE_RATE_HZ

    def build(self) -> None:
        self.folder = self.gui.add_folder("Devices", visible=False)
        self.handles: list[viser.GuiMarkdownHandle | viser.GuiDropdownHandle | viser.GuiSliderHandle] = []
        self.md: dict[tuple[str, int], viser.GuiMarkdownHandle] = {}  # (robot, sensor id) -> status markdown

    def rebuild(self) -> None:
        g = self.gui
        _remove_all(self.handles)
        self.md = {}
        any_sensor = False
        with self.folder:
            for r in self.app.robots:
                for sid, sen in sorted(r.sensors.items()):
                    mp = getattr(sen, "mapping", None)
                    if mp is None:
                        continue
                    any_sensor = True
                    label = f"{r.prefix}sensor {sid}"
                    md = g.add_markdown(device_text(label, sen))
                    fr = g.add_dropdown(f"{label} frame", FRAMES, initial_value=mp.frame,
                                        hint="frame of the device's motion: robot base, the link, the browser view")
                    tg = g.add_slider(f"{label} translation gain", min=0.0, max=1000.0, step=5.0,
                                      initial_value=round(1000.0 * mp.translation_gain * mp.full_scale[0], 1),
                                      hint="mm/s at full deflection")
                    rg = g.add_slider(f"{label} rotation gain", min=0.0, max=360.0, step=1.0,
                                      initial_value=round(math.degrees(mp.rotation_gain * mp.full_scale[1]), 1),
                                      hint="deg/s at full deflection")
                    self.md[(r.name, sid)] = md
                    self.handles += [md, fr, tg, rg]
                    self.callbacks(sen, fr, tg, rg)
        self.folder.visible = any_sensor

    def callbacks(self, sen, fr: viser.GuiDropdownHandle, tg: viser.GuiSliderHandle,
                  rg: viser.GuiSliderHandle) -> None:
        """Wire a sensor's frame dropdown and gain sliders (client values are checked)."""
        app = self.app

        @fr.on_update
        async def _(event) -> None:
            if app.allow(event.client_id, "device"):
                self.set_frame(sen, str(event.target.value))
            if event.target.value != sen.mapping.frame:  # not one of the options
                event.target.value = sen.mapping.frame

        @tg.on_update
        async def _(event) -> None:
            val = float(event.target.value)
            if math.isfinite(val) and val >= 0 and app.allow(event.client_id, "device"):
                val = min(val, float(tg.max))  # a client may send any float: the slider's range
                sen.mapping.translation_gain = val / 1000.0 / sen.mapping.full_scale[0]

        @rg.on_update
        async def _(event) -> None:
            val = float(event.target.value)
            if math.isfinite(val) and val >= 0 and app.allow(event.client_id, "device"):
                val = min(val, float(rg.max))
                sen.mapping.rotation_gain = math.radians(val) / sen.mapping.full_scale[1]

    def set_frame(self, sen, frame: str) -> None:
        """Switch a serial sensor's motion frame; "camera" uses the latest client camera."""
        if frame not in FRAMES:
            return
        R = self.app.camera.camera_R
        if frame == "camera" and R is not None:
            sen.set_camera(R)
        sen.mapping.frame = frame

    def refresh(self, now: float) -> None:
        """The status texts (only those that changed are sent)."""
        for r in list(self.app.robots):
            for sid, sen in list(r.sensors.items()):
                md = self.md.get((r.name, sid))
                if md is None:
                    continue
                text = device_text(f"{r.prefix}sensor {sid}", sen)
                if md.content != text:
                    md.content = text
