"""The simulated scene of Sun et al. (2017), Section IV, as absolute flange poses.

Reading of the paper's values (write-up in docs/conventions.md):

* ``K``: fu = 800, fv = 600, s = 0.01, u0 = 400, v0 = 280 px; image 1000 x 1000.
* ``Rm = [5, 80, 7]`` deg names no Euler convention. We read it, like every angle vector of the paper, as
  scipy ``"xyz"`` (fixed axes): ``Rm = Rz(7) Ry(80) Rx(5)``.
* ``pm = [20.21, 13.57, 17.83]`` mm; ``(Rm, pm)`` is ``T_camera_flange`` (eq. 1).
* ``X01 = [200, 200, 500]``, ``X02 = [-200, -200, 500]`` mm in the camera frame at the reference station.
* Table II: ``b_1..b_3`` are the point displacements of eq. (6) in the flange frame, ``R_4, R_5`` the
  rotations of eq. (18) (``X_h4 = R_4 X_h0``), in the same Euler reading.

The paper gives no base frame; the reference flange pose here is ``REFERENCE_T_BASE_FLANGE`` (the flange
600 mm in front of the base, 800 mm up, turned to look down). Nothing depends on it except the written
poses.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from selfcal.geometry import invert_transform, make_transform
from selfcal.sim.world import World

EULER_SEQUENCE = "xyz"
K_PAPER = np.array([[800.0, 0.01, 400.0], [0.0, 600.0, 280.0], [0.0, 0.0, 1.0]])
RM_ANGLES_DEG = (5.0, 80.0, 7.0)
PM_MM = (20.21, 13.57, 17.83)
POINTS_CAMERA_MM = ((200.0, 200.0, 500.0), (-200.0, -200.0, 500.0))
TRANSLATIONS_MM = ((20.0, 40.0, 10.0), (13.0, 20.0, 14.0), (35.0, 16.0, 28.0))
ROTATIONS_DEG = ((15.0, 30.0, 15.0), (30.0, 15.0, 25.0))
IMAGE_SIZE = (1000, 1000)
REFERENCE_T_BASE_FLANGE = make_transform(Rotation.from_euler("xyz", [180.0, 0.0, 90.0], degrees=True).as_matrix(),
                                         [600.0, 0.0, 800.0])


def _rotation(angles_deg) -> np.ndarray:
    return Rotation.from_euler(EULER_SEQUENCE, angles_deg, degrees=True).as_matrix()


def paper_world(*, depth_offset_mm: float = 0.0) -> World:
    """The paper's scene, with the reference, ``t1..t3`` (Table II ``b_i``) and ``r4, r5`` (``R_4, R_5``).

    Parameters
    ----------
    depth_offset_mm : float
        Added to the depth of P1 (Section IV-C breaks the equal-depth assumption this way).
    """
    T_camera_flange = make_transform(_rotation(RM_ANGLES_DEG), PM_MM)
    T_flange_camera = invert_transform(T_camera_flange)
    T_base_flange_ref = REFERENCE_T_BASE_FLANGE
    points_camera = np.array(POINTS_CAMERA_MM)
    points_camera[0, 2] += depth_offset_mm
    T_base_camera = T_base_flange_ref @ T_flange_camera
    points_base = points_camera @ T_base_camera[:3, :3].T + T_base_camera[:3, 3]

    # A motion (R_j, b_j) is T_flangej_flangeref, so the new flange pose is T_base_flange_ref @ inv(that).
    poses = [T_base_flange_ref]
    poses += [T_base_flange_ref @ invert_transform(make_transform(np.eye(3), b)) for b in TRANSLATIONS_MM]
    poses += [T_base_flange_ref @ invert_transform(make_transform(_rotation(r), np.zeros(3))) for r in ROTATIONS_DEG]
    return World(K=K_PAPER.copy(), T_flange_camera=T_flange_camera, points_base=points_base,
                 T_base_flange=np.array(poses), names=("ref", "t1", "t2", "t3", "r4", "r5"),
                 kinds=("reference", "translation", "translation", "translation", "rotation", "rotation"),
                 image_size=IMAGE_SIZE,
                 notes={"scene": "paper", "euler_sequence": EULER_SEQUENCE,
                        "depth_offset_mm": depth_offset_mm})
