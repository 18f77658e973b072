"""From device counts to target motion: `DeviceMapping`.

Counts are the displacement of the cap (Magellan) or the force/torque on the ball
(Spaceball): both are treated as a VELOCITY command. A `Motion` event becomes

    delta = gain * counts * dt          (m for translation, rad for the rotation vector)

with dt = the packet period when the device reports it (Spaceball `D`), else the time since
the previous packet, always capped at `max_dt` (a first packet after a rest uses
`default_dt`). Order of the steps, all on the six counts in the device's own axes:

1. `signs` per model (docs/serial-devices-protocol.md §2.7: the Magellan's Z axes are flipped to match the
   Spaceball's, as spacenavd does; both are then x right, y up, z toward the user);
2. `deadband` (counts): |c| <= deadband -> 0, larger values shifted toward 0 by it, so the
   velocity starts continuously at the edge;
3. the mode ("both" | "translation" | "rotation", cycled by the "toggle_mode" button);
4. the sensor's declared `translation N rotation M`: only the N translation axes and the M
   rotation axes with the largest normalised value (|counts| / full scale) are kept
   (N = 3 keeps all, N = 0 none, N = 1 only the dominant translation axis);
5. `dominant`: only the single largest normalised axis of the six is kept;
6. gains and dt; then the frame: for "world" and "link" the device vector is mapped by
   `axes` (3x3, device -> frame; default: a viewer standing on the frame's -y side, looking
   along +y with z up: device right = +x, up = +z, toward the viewer = -y); for "camera"
   the device axes ARE the camera axes (OpenGL convention: x right, y up, z toward the
   viewer) and the Reading carries camera_R = base_R_camera set through `set_camera`.

Buttons act on press (a key newly in the pressed set): `buttons` maps a key (1..12 or a
name such as "pick", "L", "R", "rezero", "*") to an action; "toggle_mode" is handled here,
every other action ("rezero", "reset", ...) is forwarded in `Reading.events`.
"""

from __future__ import annotations

import time

import numpy as np

from .base import FRAMES, Reading
from .events import Buttons, Motion, Reset

MODES = ("both", "translation", "rotation")

#: Default key -> action. 3003: rezero key, L, R.
DEFAULT_BUTTONS = {1: "rezero", 2: "toggle_mode", 3: "reset",
                   "rezero": "rezero", "L": "toggle_mode", "R": "reset"}

#: Viewer on the -y side, z up: device (right, up, toward viewer) -> (+x, +z, -y).
DEFAULT_AXES = np.array([[1.0, 0.0, 0.0],
                         [0.0, 0.0, -1.0],
                         [0.0, 1.0, 0.0]])

#: GL camera axes from OpenCV camera axes (x right, y down, z forward).
_CV_TO_GL = np.diag([1.0, -1.0, -1.0])

#: Per-device defaults: full scale (translation, rotation) in counts, speeds at full scale
#: (m/s, rad/s), deadband (counts), axis signs, default packet period (s).
DEVICE_DEFAULTS = {
    # KSB registers +-8000 / +-1600; the 4000 sends every 50 ms (docs/serial-devices-protocol.md §2.6, §2.7)
    "spaceball": dict(full_scale=(8000.0, 1600.0), speeds=(0.25, 1.5), deadband=20,
                      signs=(1, 1, 1, 1, 1, 1), default_dt=0.05),
    # linear output ~ +-400; Z flipped to match the Spaceball (docs/serial-devices-protocol.md §2.7, §3.3)
    "magellan": dict(full_scale=(400.0, 400.0), speeds=(0.25, 1.5), deadband=0,
                     signs=(1, 1, -1, 1, 1, -1), default_dt=0.04),
    "spaceorb": dict(full_scale=(508.0, 508.0), speeds=(0.25, 1.5), deadband=10,
                     signs=(1, 1, 1, 1, 1, 1), default_dt=0.02),
}


def _key(k):
    if isinstance(k, str) and k.strip().isdigit():
        return int(k)
    return k


class DeviceMapping:
    """Counts -> `Reading`. All options are plain attributes (change them live):

    device: "spaceball" | "magellan" | "spaceorb" (chooses the defaults below)
    translation_gain: m/s per count (default: 0.25 m/s at full scale)
    rotation_gain: rad/s per count (default: 1.5 rad/s at full scale)
    full_scale: (translation, rotation) counts, for normalising in steps 4-5
    deadband: counts; dominant: bool; signs: 6 x +-1; axes: 3x3 device -> frame
    frame: "world" | "link" | "camera"; translation, rotation: 0..3 dof kept
    buttons: {key: action}; mode: "both" | "translation" | "rotation"
    max_dt, default_dt: s
    """

    def __init__(self, device: str = "spaceball", *, translation_gain: float | None = None,
                 rotation_gain: float | None = None, full_scale: tuple[float, float] | None = None,
                 deadband: float | None = None, dominant: bool = False, signs=None, axes=None,
                 frame: str = "world", translation: int = 3, rotation: int = 3,
                 buttons: dict | None = None, mode: str = "both", max_dt: float = 0.1,
                 default_dt: float | None = None):
        if device not in DEVICE_DEFAULTS:
            raise ValueError(f"unknown device {device!r}")
        d = DEVICE_DEFAULTS[device]
        self.device = device
        self.full_scale = tuple(float(x) for x in (full_scale or d["full_scale"]))
        self.translation_gain = (d["speeds"][0] / self.full_scale[0]
                                 if translation_gain is None else float(translation_gain))
        self.rotation_gain = (d["speeds"][1] / self.full_scale[1]
                              if rotation_gain is None else float(rotation_gain))
        self.deadband = float(d["deadband"] if deadband is None else deadband)
        self.dominant = bool(dominant)
        self.signs = np.array(d["signs"] if signs is None else signs, dtype=float)
        self.axes = np.array(DEFAULT_AXES if axes is None else axes, dtype=float)
        if self.signs.shape != (6,) or self.axes.shape != (3, 3):
            raise ValueError("signs must have 6 entries and axes be 3x3")
        self.frame = frame
        if frame not in FRAMES:
            raise ValueError(f"frame must be one of {FRAMES}")
        if not (0 <= translation <= 3 and 0 <= rotation <= 3):
            raise ValueError("translation and rotation must be 0..3")
        self.translation = translation
        self.rotation = rotation
        self.buttons = {_key(k): v for k, v in (DEFAULT_BUTTONS if buttons is None else buttons).items()}
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}")
        self.mode = mode
        self.max_dt = float(max_dt)
        self.default_dt = float(d["default_dt"] if default_dt is None else default_dt)
        self.camera_R: np.ndarray | None = None
        self._pressed: frozenset = frozenset()
        self._last: float | None = None

    # -- configuration ----------------------------------------------------------------------
    def set_camera(self, R, convention: str = "opengl") -> None:
        """base_R_camera of the viewer. "opengl": camera x right, y up, z toward the viewer;
        "opencv" (viser's camera): x right, y down, z forward — converted to opengl."""
        R = np.asarray(R, dtype=float).reshape(3, 3)
        if convention == "opencv":
            R = R @ _CV_TO_GL
        elif convention != "opengl":
            raise ValueError("convention must be 'opengl' or 'opencv'")
        self.camera_R = R

    def toggle_mode(self) -> str:
        self.mode = MODES[(MODES.index(self.mode) + 1) % len(MODES)]
        return self.mode

    def reset_state(self) -> None:
        """Forget held buttons and packet timing (after a device reset or a reconnect)."""
        self._pressed = frozenset()
        self._last = None

    # -- the mapping ----------------------------------------------------------------------
    def filtered_counts(self, motion: Motion) -> np.ndarray:
        """Steps 1-5: the six signed counts that will drive the target (device axes)."""
        c = self.signs * np.array([*motion.translation, *motion.rotation], dtype=float)
        if self.deadband > 0:
            c = np.sign(c) * np.maximum(np.abs(c) - self.deadband, 0.0)
        if self.mode == "translation":
            c[3:] = 0.0
        elif self.mode == "rotation":
            c[:3] = 0.0
        u = np.abs(c) / np.repeat(self.full_scale, 3)
        for lo, keep in ((0, self.translation), (3, self.rotation)):
            if keep < 3:
                order = np.argsort(-u[lo:lo + 3], kind="stable")
                for i in order[keep:]:
                    c[lo + i] = 0.0
                    u[lo + i] = 0.0
        if self.dominant and np.any(u > 0):
            k = int(np.argmax(u))
            c = np.where(np.arange(6) == k, c, 0.0)
        return c

    def motion_delta(self, motion: Motion, dt: float) -> np.ndarray:
        """Step 6: the (6,) increment in `self.frame` for a motion held for dt seconds."""
        c = self.filtered_counts(motion)
        v = np.concatenate([self.translation_gain * c[:3], self.rotation_gain * c[3:]]) * dt
        if self.frame == "camera":
            return v
        return np.concatenate([self.axes @ v[:3], self.axes @ v[3:]])

    def packet_dt(self, motion: Motion, now: float) -> float:
        if motion.period is not None and motion.period > 0:
            dt = motion.period
        elif self._last is None:
            dt = self.default_dt
        else:
            dt = now - self._last
        self._last = now
        return min(max(dt, 0.0), self.max_dt)

    def process(self, event, now: float | None = None) -> Reading | None:
        """One decoder event -> a Reading to push (None when nothing to report)."""
        now = time.monotonic() if now is None else now
        if isinstance(event, Motion):
            delta = self.motion_delta(event, self.packet_dt(event, now))
            if not np.any(delta):
                return None
            return Reading(delta=delta, frame=self.frame,
                           camera_R=self.camera_R if self.frame == "camera" else None,
                           timestamp=now)
        if isinstance(event, Buttons):
            new = event.pressed - self._pressed
            self._pressed = event.pressed
            actions = []
            for k in sorted(new, key=lambda x: (isinstance(x, str), str(x).zfill(3))):
                action = self.buttons.get(k)
                if action == "toggle_mode":
                    self.toggle_mode()
                elif action:
                    actions.append(action)
            return Reading(events=tuple(actions), timestamp=now) if actions else None
        if isinstance(event, Reset):
            self.reset_state()
        return None
