"""Status: the singularity measure and bar of the dragged task.

Truth: the singular values of the task Jacobian computed here with numpy."""

from __future__ import annotations

import numpy as np
import pytest
import viser

from cinegen_app.scene.app import App, Source


PLANAR_2R = """RAFF Planar
sensor 1 { translation 3 rotation 0 device gizmo }
robot arm {
  link 1 { pred 0 parameters { theta 0 r 0 } type revolute }
  link 2 { pred 1 parameters { d 300 theta 90 r 0 } type revolute }
  frame 3 { pred 2 parameters { d 200 } }
  constraint { link 3 sensor ( 1 0 ) }
}
"""



def test_singularity_panel_turns_red_when_the_arm_stretches():
    """Truth: the planar 2R arm's position Jacobian (closed form): at theta2 = 90 deg its in-plane
    singular values are l1*l2/... > 0 (rank 2, the z row is structurally zero); stretched
    (theta2 = 0) the smallest in-plane one is 0 -> the bar goes to 0 and red."""
    from cinegen_app import parse_raff
    doc = parse_raff(PLANAR_2R)
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    app = App(server, [Source("planar", None, doc)], rate=200, watch=False)
    try:
        v = app.robots[0]
        smin, manip, node = v.singularity()
        assert node == 3
        # closed form at theta2 = 90 deg: J_xy = [[-l2, -l2], [l1, 0]] (l1 = 0.3, l2 = 0.2)
        ref = np.linalg.svd(np.array([[-0.2, -0.2], [0.3, 0.0]]), compute_uv=False)
        assert smin == pytest.approx(ref.min(), rel=1e-6)
        assert manip == pytest.approx(np.prod(ref), rel=1e-6)
        app.update_gui()
        assert app.panels.singularity.bar.color == "green" and app.panels.singularity.bar.value == pytest.approx(100.0)
        v.engine.set_joint(2, 0.0)
        smin, manip, _ = v.singularity()
        assert smin < 1e-9
        app.update_gui()
        assert app.panels.singularity.bar.color == "red" and app.panels.singularity.bar.value < 1e-6
    finally:
        app.close()
        server.stop()
