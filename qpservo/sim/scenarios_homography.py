r"""Scenario ``panda_2half_homography``: 2-1/2D visual servoing without a model of the target.

The same Panda, ArUco marker, desired pose (0.45 m ahead, facing it) and start as ``panda_2half``
(the camera turned 145 deg from the desired one, the marker off-centre), but the features come from
the homography between the desired image and the current one of the marker's four corners
(:class:`~.tasks_homography.HomographyTwoHalfDTask`, :mod:`qpservo.vision.homography`): no marker
size, no pose estimate. ``panda_2half`` computes the same features from the solvePnP marker pose.

The law knows one metric scalar, the marker centre's depth at the desired pose (0.45 m). The
reference point is the plane point imaged at the centroid of the desired corners, here the marker
centre, so both scenarios servo the same feature and converge to the same image. The prior on the
target normal is ``(0, 0, 1)``: the marker faces the desired camera.
"""

from __future__ import annotations

from .scenarios import register_scenario, scenario
from .tasks_homography import HomographyTwoHalfDTask

NAME = "panda_2half_homography"

PANDA_2HALF_HOMOGRAPHY = register_scenario(scenario("panda_2half").replace(
    name=NAME,
    description="Panda 2-1/2D servoing without a target model: rotation and depth ratio from the "
    "homography of the ArUco corners between the desired and the current images (Malis 1999; the "
    "solution in front of both cameras with the normal nearest the previous one), from the PBVS start.",
    task=HomographyTwoHalfDTask,
))
