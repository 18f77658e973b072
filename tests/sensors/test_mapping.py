"""DeviceMapping: counts -> Reading.delta. Truths: the velocity law delta = gain*counts*dt
stated in mapping.py's contract, the axis conventions of docs/serial-devices-protocol.md (§2.7: Magellan Z
flipped to the Spaceball's), hand-computed axis permutations and camera rotations."""

import numpy as np
import pytest

from cinegen_app.sensors.events import Buttons, Motion, Reset
from cinegen_app.sensors.mapping import DeviceMapping


def test_velocity_law_with_device_period():
    """A Spaceball D with period 50 ms: delta = gain * counts * 0.05, device (right, up,
    toward viewer) -> world (+x, +z, -y) by the default axes."""
    m = DeviceMapping("spaceball", translation_gain=1e-4, rotation_gain=2e-3, deadband=0)
    r = m.process(Motion((1000, 2000, 3000), (100, 200, 300), 0.05), now=10.0)
    assert r.frame == "world"
    np.testing.assert_allclose(r.delta, [1e-4 * 1000 * 0.05, -1e-4 * 3000 * 0.05, 1e-4 * 2000 * 0.05,
                                         2e-3 * 100 * 0.05, -2e-3 * 300 * 0.05, 2e-3 * 200 * 0.05])


def test_dt_from_arrival_times_capped():
    """No period (Magellan): first packet default_dt, then time since the previous packet,
    capped at max_dt."""
    m = DeviceMapping("magellan", translation_gain=1e-3, deadband=0, default_dt=0.04, max_dt=0.1,
                      axes=np.eye(3))
    mo = Motion((100, 0, 0), (0, 0, 0), None)
    assert m.process(mo, now=5.0).delta[0] == pytest.approx(1e-3 * 100 * 0.04)
    assert m.process(mo, now=5.03).delta[0] == pytest.approx(1e-3 * 100 * 0.03)
    assert m.process(mo, now=9.0).delta[0] == pytest.approx(1e-3 * 100 * 0.1)


def test_magellan_z_flipped():
    """§2.7: spacenavd flips the Magellan's Z (translation and rotation) to match the Spaceball."""
    kw = dict(translation_gain=1.0, rotation_gain=1.0, deadband=0, axes=np.eye(3))
    mo = Motion((1, 2, 3), (4, 5, 6), 1.0)
    sb = DeviceMapping("spaceball", max_dt=1.0, **kw).process(mo, now=0).delta
    mg = DeviceMapping("magellan", max_dt=1.0, **kw).process(Motion((1, 2, 3), (4, 5, 6), 1.0), now=0).delta
    np.testing.assert_allclose(sb, [1, 2, 3, 4, 5, 6])
    np.testing.assert_allclose(mg, [1, 2, -3, 4, 5, -6])


def test_deadband_dominant_and_dof_limits():
    """Deadband zeroes |c| <= db and shifts the rest; translation N keeps the N largest
    translation axes; dominant keeps the single largest normalised axis."""
    m = DeviceMapping("spaceball", deadband=10, full_scale=(1000, 100), axes=np.eye(3))
    np.testing.assert_allclose(m.filtered_counts(Motion((5, -50, 10), (-11, 0, 0), None)),
                               [0, -40, 0, -1, 0, 0])
    m = DeviceMapping("spaceball", deadband=0, full_scale=(1000, 100), translation=1, rotation=2)
    np.testing.assert_allclose(m.filtered_counts(Motion((100, -300, 200), (5, -7, 6), None)),
                               [0, -300, 0, 0, -7, 6])
    m = DeviceMapping("spaceball", deadband=0, full_scale=(1000, 100), dominant=True)
    # 300/1000 = 0.3 < 40/100 = 0.4: the rotation wins
    np.testing.assert_allclose(m.filtered_counts(Motion((100, -300, 200), (5, 40, 6), None)),
                               [0, 0, 0, 0, 40, 0])
    m = DeviceMapping("spaceball", deadband=0, translation=0, rotation=0)
    assert m.process(Motion((100, 300, 200), (5, 40, 6), 0.05)) is None


def test_camera_frame_opencv_pose():
    """A viser (OpenCV) camera looking along world +x with z up: right = -y, up = +z,
    toward the viewer = -x; the Reading's camera_R (GL) maps device axes accordingly."""
    R_cv = np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]], dtype=float)  # columns x_cv y_cv z_cv
    m = DeviceMapping("spaceball", translation_gain=1.0, deadband=0, frame="camera", max_dt=1.0)
    m.set_camera(R_cv, convention="opencv")
    for counts, world in [((1, 0, 0), (0, -1, 0)), ((0, 1, 0), (0, 0, 1)), ((0, 0, 1), (-1, 0, 0))]:
        r = m.process(Motion(counts, (0, 0, 0), 1.0), now=0)
        assert r.frame == "camera"
        np.testing.assert_allclose(r.camera_R @ r.delta[:3], world, atol=1e-12)


def test_buttons_default_actions_and_toggle():
    """Defaults: 1 rezero, 2 toggle_mode (both -> translation -> rotation -> both), 3 reset;
    actions fire on press only; a device reset forgets held keys."""
    m = DeviceMapping("spaceball", deadband=0)
    assert m.process(Buttons(frozenset({1})), now=0).events == ("rezero",)
    assert m.process(Buttons(frozenset({1})), now=0) is None  # still held
    assert m.process(Buttons(frozenset({1, 3})), now=0).events == ("reset",)
    assert m.process(Buttons(frozenset()), now=0) is None
    assert m.process(Buttons(frozenset({2})), now=0) is None and m.mode == "translation"
    r = m.process(Motion((100, 0, 0), (0, 0, 500), 0.05), now=0)
    assert r.delta[0] > 0 and not np.any(r.delta[3:])
    m.process(Buttons(frozenset()), now=0)
    m.process(Buttons(frozenset({2})), now=0)
    assert m.mode == "rotation"
    m.process(Reset("@1"), now=0)
    m.process(Buttons(frozenset({2})), now=0)
    assert m.mode == "both"


def test_buttons_custom_map():
    """A configurable dict, keys may be strings of digits (from a config file) or names."""
    m = DeviceMapping("magellan", buttons={"4": "reset", "*": "rezero"})
    assert m.process(Buttons(frozenset({4, "*"})), now=0).events == ("reset", "rezero")
    assert m.process(Buttons(frozenset({1, 4, "*"})), now=0) is None
