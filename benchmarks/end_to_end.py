"""Images to calibration: ``selfcal extract`` + ``selfcal solve`` against OpenCV's board pipeline.

    python benchmarks/end_to_end.py prepare /tmp/e2e      # render the six images once
    farm-bench -n 5 --timeout 900 -- sh -c 'selfcal extract --images "/tmp/e2e/*.png" --poses /tmp/e2e/poses.csv \\
        --pose-format csv:xyz_quat_wxyz --units mm --detector chessboard:28x17 --points 0,475 \\
        --out /tmp/e2e/session.json && selfcal solve /tmp/e2e/session.json' \\
        --vs 'python benchmarks/end_to_end.py opencv /tmp/e2e'

The scene is the six-image protocol of the paper on a 28 x 17 chessboard (476 inner corners, 25 mm squares,
500 mm away) imaged by a 1928 x 1208 camera: a reference, three pure translations and two rotations, rendered
by :mod:`selfcal.sim.render`. ``opencv`` runs what a board user runs on the same images:
``findChessboardCornersSB`` on each, ``calibrateCamera`` and ``calibrateHandEye`` (Park).
"""

from __future__ import annotations

import csv
import sys
from pathlib import Path

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from selfcal.geometry import invert_transform, make_transform, transform_to_pose
from selfcal.sim.paper import paper_world
from selfcal.sim.render import background_card, board_card, render_world
from selfcal.sim.world import World

COLS, ROWS, SQUARE_MM = 28, 17, 25.0
K = np.array([[1400.0, 0.0, 963.5], [0.0, 1400.0, 603.5], [0.0, 0.0, 1.0]])
IMAGE_SIZE = (1928, 1208)


def protocol_world() -> tuple[World, object]:
    base = paper_world()
    T_base_flange_ref = base.T_base_flange[0]
    T_base_camera = T_base_flange_ref @ base.T_flange_camera
    width, height = (COLS + 1) * SQUARE_MM, (ROWS + 1) * SQUARE_MM
    card, corners = board_card(T_base_camera @ make_transform(Rotation.from_euler("x", 8, degrees=True).as_matrix(),
                                                              [-width / 2, -height / 2, 700.0]), COLS, ROWS, SQUARE_MM)
    poses = [T_base_flange_ref]
    for d in ([30.0, 5.0, 0.0], [-5.0, 30.0, 5.0], [5.0, 0.0, 40.0]):
        poses.append(make_transform(T_base_flange_ref[:3, :3], T_base_flange_ref[:3, 3] + T_base_camera[:3, :3] @ d))
    for rotvec in ([4.0, 0.0, 3.0], [0.0, -4.0, -3.0]):
        turn = Rotation.from_rotvec(rotvec, degrees=True).as_matrix()
        poses.append(T_base_flange_ref @ invert_transform(make_transform(turn, np.zeros(3))))
    world = World(K=K, T_flange_camera=base.T_flange_camera, points_base=corners, T_base_flange=np.array(poses),
                  names=("ref", "t1", "t2", "t3", "r4", "r5"), kinds=("reference",) + ("translation",) * 3
                  + ("rotation",) * 2, image_size=IMAGE_SIZE)
    return world, card


def prepare(folder: Path) -> None:
    world, card = protocol_world()
    paths = render_world(world, folder, rng=np.random.default_rng(0),
                         cards=[card, background_card(world, np.random.default_rng(1))])
    with (folder / "poses.csv").open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["image", "x", "y", "z", "qw", "qx", "qy", "qz"])
        for path, T in zip(paths, world.T_base_flange):
            writer.writerow([path.name, *transform_to_pose(T, "xyz_quat_wxyz", degrees=True)])


def opencv(folder: Path) -> None:
    world, _ = protocol_world()
    object_points = np.zeros((COLS * ROWS, 3), np.float32)
    object_points[:, :2] = np.mgrid[0:COLS, 0:ROWS].T.reshape(-1, 2) * SQUARE_MM
    image_points = []
    for name in world.names:
        gray = cv2.imread(str(folder / f"{name}.png"), cv2.IMREAD_GRAYSCALE)
        found, corners = cv2.findChessboardCornersSB(gray, (COLS, ROWS), flags=cv2.CALIB_CB_NORMALIZE_IMAGE)
        if not found:
            sys.exit(f"{name}: board not found")
        image_points.append(corners)
    _, K_found, distortion, rvecs, tvecs = cv2.calibrateCamera([object_points] * len(image_points), image_points,
                                                               IMAGE_SIZE, None, None)
    R, t = cv2.calibrateHandEye([T[:3, :3] for T in world.T_base_flange], [T[:3, 3:4] for T in world.T_base_flange],
                                [cv2.Rodrigues(r)[0] for r in rvecs], tvecs, method=cv2.CALIB_HAND_EYE_PARK)
    print(f"fu {K_found[0, 0]:.2f}, t_cam2gripper {np.ravel(t).round(2).tolist()}")


if __name__ == "__main__":
    {"prepare": prepare, "opencv": opencv}[sys.argv[1]](Path(sys.argv[2]))
