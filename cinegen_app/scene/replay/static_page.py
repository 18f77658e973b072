"""`cinegen publish FILE.mcap --out DIR`: a self-contained static page replaying the session.

DIR gets:

- ``viewer/``: viser's own client build, copied from the installed viser wheel
  (``viser/client/build/``); it plays ``.viser`` scene recordings given by its
  ``playbackPath`` URL parameter, in the browser alone;
- ``<recording>.viser``: the session, made by viser's scene serializer: the robots are drawn
  once (from the recording's attached files) on a local ViserServer (127.0.0.1, any free
  port, no client needed), then for each display frame the link poses are set and
  ``insert_sleep(1 / fps)`` is recorded;
- ``index.html``, ``style.css``, ``logo.svg`` from the template in the repository's
  ``static/publish/``: a header and the viewer in a frame.

Any static web host serves DIR (e.g. ``python -m http.server -d DIR``); no Python runs there.
"""

from __future__ import annotations

import html
import os
import shutil
from pathlib import Path

import numpy as np

from ...record.reader import open_recording

#: Frames per second of the published animation.
FPS = 30.0
TEMPLATE_FILES = ("index.html", "style.css", "logo.svg")


def template_dir() -> Path:
    """The page template folder (`publish/` of the shipped web assets)."""
    from ...library import static_dir
    return static_dir() / "publish"


def viser_client_build() -> Path:
    import viser

    build = Path(viser.__file__).resolve().parent / "client" / "build"
    if not (build / "index.html").is_file():
        raise FileNotFoundError(f"viser's client build is missing ({build}); reinstall viser")
    return build


def record_scene(rec, fps: float = FPS, max_seconds: float | None = None) -> tuple[bytes, tuple]:
    """The session as .viser bytes and the (camera position, look-at) that frames it."""
    import viser

    from ..progress import progress
    from .drawings import build_scene, show_at

    import contextlib
    import io

    quiet = io.StringIO()  # viser prints its URL banner; this server is only a scene builder
    with contextlib.redirect_stdout(quiet):
        server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        drawings, cam = build_scene(server, rec)
        show_at(rec, drawings, rec.start)
        serializer = server.get_scene_serializer()
        end = rec.end if max_seconds is None else min(rec.end, rec.start + max_seconds)
        dt = 1.0 / float(fps)
        # frame times from the start (an arange on the recording's epoch clock, ~1.7e9 s, would
        # round its step to the clock's 0.24 us resolution and fall short of the last sample);
        # the last frame shows the end
        times = rec.start + np.arange(0.0, end - rec.start + 0.5 * dt, dt)
        times[-1] = end
        n_frames = len(times)
        with progress(None, "Publishing the recording", total=n_frames) as p:  # in the terminal
            for k, t in enumerate(times):
                show_at(rec, drawings, float(t))
                serializer.insert_sleep(dt)
                p.update(k + 1, total=n_frames)
        data = serializer.serialize()
    finally:
        with contextlib.redirect_stdout(quiet):
            server.stop()
    return data, cam


def publish(mcap_path: str | os.PathLike, out_dir: str | os.PathLike, fps: float = FPS,
            title: str | None = None) -> Path:
    """Write the static folder; return the path of its index.html."""
    mcap_path, out = Path(mcap_path), Path(out_dir)
    rec = open_recording(mcap_path)
    if not rec.robots:
        raise ValueError(f"{mcap_path}: no robot attached to this recording")
    data, (pos, look) = record_scene(rec, fps)
    out.mkdir(parents=True, exist_ok=True)
    viewer = out / "viewer"
    if viewer.exists():
        shutil.rmtree(viewer)
    shutil.copytree(viser_client_build(), viewer)
    viser_name = f"{mcap_path.stem}.viser"
    (out / viser_name).write_bytes(data)
    for name in TEMPLATE_FILES[1:]:
        shutil.copyfile(template_dir() / name, out / name)
    names = ", ".join(rec.robots)
    summary = (f"{names}: {rec.end - rec.start:.1f} s recorded"
               + (f", {len(rec.events)} events" if rec.events else "")
               + (" (truncated recording)" if rec.truncated else ""))

    def vec(v) -> str:
        return ",".join(f"{float(x):.4f}" for x in v)

    camera = (f', initialCameraPosition: "{vec(pos)}", initialCameraLookAt: "{vec(look)}", '
              f'initialCameraUp: "0,0,1"')
    page = (template_dir() / "index.html").read_text()
    page = (page.replace("{{title}}", html.escape(title or f"{names} session"))
                .replace("{{summary}}", html.escape(summary))
                .replace("{{viser_file}}", viser_name)
                .replace("{{camera_params}}", camera))
    index = out / "index.html"
    index.write_text(page)
    return index
