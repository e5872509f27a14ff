"""Scene.camera_intrinsics against MuJoCo's renderer: the fovy camera and the sensor camera
(focal/focalpixel, principal/principalpixel, sensorsize)."""

import numpy as np
import pytest

from qpservo.sim.scene import Scene

CAMERA = """<mujoco><visual><global offwidth="1000" offheight="1000"/><headlight ambient="1 1 1" diffuse="0 0 0"/>
</visual><worldbody><body name="camera"><camera name="camera" quat="0 1 0 0" {attrs} resolution="{w} {h}"/></body>
<geom type="sphere" size="0.01" pos="{pos}" rgba="1 1 1 1"/></worldbody></mujoco>"""

CAMERAS = [
    (640, 480, 'fovy="50"'),
    (640, 480, 'focalpixel="700 500" principalpixel="-15 10" sensorsize="0.0064 0.0048"'),
    (640, 480, 'focalpixel="600 600" principalpixel="25 60" sensorsize="0.0064 0.0048"'),
    (800, 400, 'focalpixel="650 420" principalpixel="40 -30" sensorsize="0.0064 0.0048"'),
    (400, 600, 'focal="0.004 0.005" principal="0.0002 -0.0003" sensorsize="0.0032 0.0048"'),
]


def blob_centre(img):
    """Intensity-weighted centroid (u, v) [px] of the white ball, pixel-corner convention (+0.5)."""
    grey = img.astype(float).sum(axis=2)
    mask = grey > 300
    vs, us = np.nonzero(mask)
    w = grey[mask]
    assert len(us) > 20
    return (us * w).sum() / w.sum() + 0.5, (vs * w).sum() / w.sum() + 0.5


@pytest.mark.parametrize("w, h, attrs", CAMERAS)
def test_intrinsics_project_where_mujoco_renders(tmp_path, w, h, attrs):
    """The ball's projection with camera_intrinsics is its rendered centroid to 0.2 px: at the principal
    point (on the optical axis, which checks the sign of the principal offset) and off axis (focal
    lengths). A sensor camera used to get the fovy branch: up to 60 px off."""
    for cP in ((0.0, 0.0, 1.0), (0.25, -0.12, 1.5), (-0.3, 0.2, 1.2)):
        file = tmp_path / "cam.xml"
        # the body "camera" is the vision frame: the MuJoCo camera is turned by diag(1, -1, -1) in it
        file.write_text(CAMERA.format(attrs=attrs, w=w, h=h, pos=" ".join(map(str, cP))))
        scene = Scene(file)
        try:
            camera = scene.camera_intrinsics("camera")
            assert (camera.width, camera.height) == (w, h)
            projected = np.array([camera.u0 + camera.px * cP[0] / cP[2], camera.v0 + camera.py * cP[1] / cP[2]])
            rendered = np.array(blob_centre(scene.render("camera", w, h)))
        finally:
            scene.close()
        np.testing.assert_allclose(projected, rendered, atol=0.2, err_msg=f"{attrs} {cP}")
