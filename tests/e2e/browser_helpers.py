"""Browser test helpers: launch Debian's Chromium through Playwright, open the app, project points, drag."""

from __future__ import annotations

import contextlib
import io
import os
import time
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import urlencode

import numpy as np

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--no-sandbox",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]


def chromium_missing_reason() -> str | None:
    if os.path.exists(CHROMIUM) and os.access(CHROMIUM, os.X_OK):
        return None
    return f"{CHROMIUM} is missing (install Debian's chromium: apt-get install -y chromium); browser tests NOT run"


def launch(playwright, extra_args: tuple[str, ...] = ()):
    return playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS + list(extra_args))


def require_chromium() -> None:
    """Skip the calling test when Debian's Chromium is missing, with a loud warning; under CI=true fail."""
    from missing import skip_or_fail

    reason = chromium_missing_reason()
    if reason:
        skip_or_fail(reason)


def browser_session(extra_args: tuple[str, ...] = ()):
    """Generator for a module-scoped `browser` fixture: one launched Chromium, closed at the end
    (`yield from browser_session()`); skips as `require_chromium` does."""
    require_chromium()
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = launch(p, extra_args)
        try:
            yield b
        finally:
            b.close()


@dataclass
class Camera:
    """A pinhole camera in the viser world frame (z up); `fov` vertical, radians (three.js convention)."""

    position: tuple[float, float, float]
    look_at: tuple[float, float, float]
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)
    fov: float = 0.7

    def query(self) -> str:
        """URL parameters viser's client reads for its initial camera (App.tsx: initialCamera*)."""
        f = lambda v: ",".join(f"{x:.6f}" for x in v)  # noqa: E731
        return urlencode(
            {
                "initialCameraPosition": f(self.position),
                "initialCameraLookAt": f(self.look_at),
                "initialCameraUp": f(self.up),
                "initialCameraFov": f"{self.fov:.6f}",
            }
        )

    def project(self, p, width: int, height: int) -> tuple[float, float]:
        """Pixel (x right, y down) of world point p in a width x height canvas."""
        pos, tgt, up = (np.asarray(v, float) for v in (self.position, self.look_at, self.up))
        z = tgt - pos
        z /= np.linalg.norm(z)
        x = np.cross(z, up)
        x /= np.linalg.norm(x)
        y = np.cross(x, z)
        d = np.asarray(p, float) - pos
        depth = d @ z
        f = (height / 2) / np.tan(self.fov / 2)
        return width / 2 + f * (d @ x) / depth, height / 2 - f * (d @ y) / depth


class ViewerCamera:
    """The camera the page actually renders with, as the browser reports it to the server: the last
    ViewerCameraMessage it sent over the websocket (viser's CameraControls.tsx: `wxyz`/`position` =
    world_T_camera in the OpenCV convention, x right, y down, z forward; `fov` vertical, radians).
    Attach before the page loads."""

    def __init__(self, page) -> None:
        import msgpack

        self._msgpack = msgpack
        self.last: dict | None = None
        self.count = 0
        page.on("websocket", self._on_ws)

    def _on_ws(self, ws) -> None:
        ws.on("framesent", self._on_frame)

    def _on_frame(self, payload) -> None:
        if isinstance(payload, str):
            return
        try:
            m = self._msgpack.unpackb(payload, raw=False)
        except Exception:
            return
        if isinstance(m, dict) and m.get("type") == "ViewerCameraMessage":
            self.last = m
            self.count += 1

    def wait_stable(self, quiet: float = 0.5, timeout: float = 10.0) -> dict:
        """Wait until no new camera message arrived for `quiet` s (the camera stopped moving)."""
        deadline = time.monotonic() + timeout
        n, since = self.count, time.monotonic()
        while time.monotonic() < deadline:
            time.sleep(0.05)
            if self.count != n:
                n, since = self.count, time.monotonic()
            elif self.last is not None and time.monotonic() - since >= quiet:
                return self.last
        raise TimeoutError("the page never reported a steady camera")

    def project(self, p, width: float, height: float) -> tuple[float, float]:
        """CSS pixel (x right, y down) of world point p in a width x height canvas."""
        from cinegen_app.client import quat_to_matrix

        m = self.last
        if m is None:
            raise RuntimeError("no ViewerCameraMessage seen yet")
        r = quat_to_matrix(m["wxyz"])
        pc = r.T @ (np.asarray(p, float) - np.asarray(m["position"], float))
        f = (height / 2) / np.tan(m["fov"] / 2)
        return width / 2 + f * pc[0] / pc[2], height / 2 + f * pc[1] / pc[2]


def open_app(page, url: str, camera: Camera | None = None, timeout_ms: float = 30_000) -> None:
    """Load the page (optionally with an initial camera; the app may override it) and wait until the
    GUI arrived over the websocket."""
    page.goto(url.rstrip("/") + "/" + ("?" + camera.query() if camera else ""))
    page.get_by_text("Reset to home").first.wait_for(timeout=timeout_ms)
    page.locator("canvas").first.wait_for(timeout=timeout_ms)
    # close viser's "software WebGL" notification (it appears once WebGL is up) so it does not cover the scene
    try:
        page.locator(".mantine-Notification-closeButton").first.click(timeout=4000)
    except Exception:
        pass


def zoom(page, camera: "ViewerCamera", point, clicks: int = 6, delta: float = -200) -> None:
    """Mouse-wheel zoom towards the world point `point` (as a user would); waits for the camera to settle."""
    left, top, w, h = page.eval_on_selector(
        "canvas", "c => { const r = c.getBoundingClientRect(); return [r.left, r.top, r.width, r.height]; }")
    camera.wait_stable()
    cx, cy = camera.project(point, w, h)
    page.mouse.move(left + cx, top + cy)
    for _ in range(clicks):
        page.mouse.wheel(0, delta)
        time.sleep(0.05)
    camera.wait_stable()


def screenshot_array(page, path=None) -> np.ndarray:
    """The page (or a locator, e.g. a canvas) as an RGB integer array; optionally saved to `path`.

    A locator is taken as that region of its page: Playwright's own element screenshot first waits
    for two animation frames with the same box, which software WebGL on a busy machine can delay
    past its timeout, and a canvas does not move."""
    from PIL import Image

    clip = None
    if hasattr(page, "bounding_box"):  # a Locator: its box on the page (frames included)
        clip, page = page.bounding_box(), page.page
    png = page.screenshot(path=str(path) if path else None, clip=clip)
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)


def stable_screenshot(page, at_least: float = 1.0, timeout: float = 15.0, region=None,
                      changed: float = 0.002, path=None) -> np.ndarray:
    """A screenshot once the picture stopped changing: after `at_least` s, screenshots 0.5 s apart until
    two in a row differ in under `changed` of the pixels of `region` (a column slice; default all) and
    no notification is open (software WebGL draws a new state over several frames, and a late toast
    covers the scene). Gives the last one at `timeout`; optionally saved to `path`."""
    time.sleep(at_least)
    close_notifications(page)
    last = screenshot_array(page)
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        time.sleep(0.5)
        open_toasts = close_notifications(page)
        img = screenshot_array(page)
        a, b = (last, img) if region is None else (last[:, region], img[:, region])
        last = img
        if not open_toasts and (np.abs(a - b).max(axis=2) > 40).mean() < changed:
            break
    if path is not None:
        from PIL import Image

        Image.fromarray(last.astype(np.uint8)).save(str(path))
    return last


def close_notifications(page) -> int:
    """Close the page's notifications (a late toast over the scene would take a drag); how many
    were open."""
    buttons = page.locator(".mantine-Notification-closeButton")
    n = buttons.count()
    for k in range(n):
        try:
            buttons.nth(k).click(timeout=1000)
        except Exception:
            pass
    return n


def mouse_drag(page, start, end, steps: int = 20, dt: float = 0.03, on_step=None) -> None:
    """Press at `start`, move to `end` in `steps` moves `dt` s apart, release. on_step(i) after each move."""
    page.mouse.move(*start)
    time.sleep(0.1)
    page.mouse.down()
    for i in range(1, steps + 1):
        t = i / steps
        page.mouse.move(start[0] + (end[0] - start[0]) * t, start[1] + (end[1] - start[1]) * t)
        time.sleep(dt)
        if on_step is not None:
            on_step(i)
    time.sleep(0.1)  # the browser throttles drag messages to one per 50 ms
    page.mouse.up()


def gizmo_arrow_grip(pose: np.ndarray, scale: float, axis: int = 0, at: float = 0.85) -> np.ndarray:
    """World point on the translation arrow of a drei PivotControls (viser transform controls) along the
    gizmo's local `axis`: the arrow runs from the origin to `scale` (cone at the end); `at` of its length
    is clear of the rotation arcs and plane handles near the origin."""
    return pose[:3, 3] + at * scale * pose[:3, axis]


__all__ = [
    "CHROMIUM",
    "CHROMIUM_ARGS",
    "Camera",
    "ViewerCamera",
    "browser_session",
    "chromium_missing_reason",
    "gizmo_arrow_grip",
    "launch",
    "mouse_drag",
    "open_app",
    "require_chromium",
    "zoom",
    "screenshot_array",
]


def drag_in_background(client, gizmo: str, offset, steps: int, period: float = 0.05):
    """The headless client drags `gizmo` by `offset` (m, world frame) in `steps` updates `period` s
    apart, in a thread of its own (the browser looks meanwhile); the started thread."""
    import threading

    start = client.pose(gizmo)

    def drag() -> None:
        client.drag_start(gizmo)
        for i in range(1, steps + 1):
            target = start.copy()
            target[:3, 3] += np.asarray(offset, dtype=float) * i / steps
            client.drag_update(gizmo, target)
            time.sleep(period)
        client.drag_end(gizmo)

    thread = threading.Thread(target=drag, daemon=True)
    thread.start()
    return thread


@contextlib.contextmanager
def linked_panda(sim_args, repo: Path | None = None):
    """robots/panda.raff served with `--driver zenoh`, linked to `cinegen robot-sim` (with
    `sim_args`, e.g. ``["--latency", "0.3"]``) on a free loopback port, and a client connected to
    the link's "link ok"; yields (server, client); the simulated robot is stopped at the end."""
    import subprocess
    import sys

    from cinegen_app.client import Client
    from cinegen_app.testing import ServerProcess, free_port

    repo = repo or Path(__file__).resolve().parents[2]
    panda = repo / "robots" / "panda.raff"
    ep = f"tcp/127.0.0.1:{free_port()}"
    env = dict(os.environ, PYTHONPATH=str(repo), NUMBA_NUM_THREADS="1")
    sim = subprocess.Popen([sys.executable, "-m", "cinegen_app.cli", "robot-sim", str(panda), *sim_args,
                            "--zenoh-listen", ep], env=env, stdout=subprocess.DEVNULL)
    try:
        with ServerProcess([panda], cwd=repo, extra_args=["--driver", "zenoh", "--zenoh-connect", ep]) as srv, \
                Client.connect(srv.url) as client:
            client.wait_for_scene()
            client.wait_for(lambda: any("link ok" in t for t in client.gui_texts()), timeout=60)
            yield srv, client
    finally:
        sim.terminate()
        sim.wait(timeout=10)

