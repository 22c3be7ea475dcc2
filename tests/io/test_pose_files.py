"""Robot pose files (CSV in any convention, row-major 4x4, ViSP) and the pairing of images with poses."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from helpers import write_pose_csv
from selfcal.errors import InputError
from selfcal.geometry import transform_to_pose
from selfcal.io.pose_files import (natural_key, pair_images_with_poses, read_pose_csv, read_poses, read_rowmajor4x4,
                                   read_visp_pose)
from selfcal.sim.scenes import rich_world

WORLD = rich_world()


@pytest.mark.parametrize("convention", ["xyz_quat_wxyz", "xyz_quat_xyzw", "kuka_abc", "fanuc_wpr", "ur_rotvec",
                                        "abb_quat", "matrix", "xyz_euler_ZYX"])
def test_csv_poses_round_trip(tmp_path, convention):
    path = tmp_path / "poses.csv"
    write_pose_csv(path, WORLD.T_base_flange, convention, degrees=convention != "ur_rotvec")
    poses, names = read_pose_csv(path, convention, degrees=convention != "ur_rotvec")
    assert names is None and np.allclose(poses, WORLD.T_base_flange, atol=1e-9)


def test_csv_columns_in_any_order_and_the_image_column(tmp_path):
    path = tmp_path / "poses.csv"
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["QW", "x", "image", "z", "y", "qz", "qy", "qx"])
        for i, T in enumerate(WORLD.T_base_flange):
            x, y, z, qw, qx, qy, qz = transform_to_pose(T, "xyz_quat_wxyz", degrees=True)
            writer.writerow([qw, x, f"img{i}.png", z, y, qz, qy, qx])
    poses, names = read_pose_csv(path, "xyz_quat_wxyz", degrees=True)
    assert names == [f"img{i}.png" for i in range(len(WORLD.names))]
    assert np.allclose(poses, WORLD.T_base_flange, atol=1e-9)


def test_pose_file_errors(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("x,y,z,a,b\n1,2,3,4,5\n")
    with pytest.raises(InputError, match="lacks column.*c"):
        read_pose_csv(bad, "kuka_abc", degrees=True)
    bad.write_text("x,y,z,a,b,c\n1,2,3,4,five,6\n")
    with pytest.raises(InputError, match="line 2"):
        read_pose_csv(bad, "kuka_abc", degrees=True)
    with pytest.raises(InputError, match="--angle-unit"):
        read_poses(str(bad), "csv:kuka_abc")
    text = tmp_path / "poses.txt"
    text.write_text("1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1\n1 0 0 0\n")
    with pytest.raises(InputError, match="line 2"):
        read_rowmajor4x4(text)
    with pytest.raises(InputError, match="unknown pose format"):
        read_poses(str(text), "rowmajor3x4")
    assert sorted(["im10.png", "im2.png", "im1.png"], key=natural_key) == ["im1.png", "im2.png", "im10.png"]




def test_images_pair_with_poses_by_sorted_name_or_by_the_image_column(tmp_path):
    for name in ("im10.png", "im2.png", "im1.png"):
        (tmp_path / name).write_bytes(b"")
    poses = WORLD.T_base_flange[:3]
    write_pose_csv(tmp_path / "by_order.csv", poses, "xyz_quat_wxyz")
    images, paired, unit = pair_images_with_poses(str(tmp_path / "im*.png"), str(tmp_path / "by_order.csv"),
                                                  "csv:xyz_quat_wxyz")
    assert [p.name for p in images] == ["im1.png", "im2.png", "im10.png"] and unit is None
    assert np.allclose(paired, poses, atol=1e-9)
    write_pose_csv(tmp_path / "by_name.csv", poses, "xyz_quat_wxyz", names=["im10.png", "im1", "im2.png"])
    _, paired, _ = pair_images_with_poses(str(tmp_path / "im*.png"), str(tmp_path / "by_name.csv"),
                                          "csv:xyz_quat_wxyz")
    assert np.allclose(paired, poses[[1, 2, 0]], atol=1e-9)


def test_pairing_errors_name_the_files(tmp_path):
    (tmp_path / "a.png").write_bytes(b"")
    write_pose_csv(tmp_path / "two.csv", WORLD.T_base_flange[:2], "xyz_quat_wxyz")
    with pytest.raises(InputError, match="1 images match .* holds 2 poses"):
        pair_images_with_poses(str(tmp_path / "*.png"), str(tmp_path / "two.csv"), "csv:xyz_quat_wxyz")
    with pytest.raises(InputError, match="no file matches"):
        pair_images_with_poses(str(tmp_path / "*.jpg"), str(tmp_path / "two.csv"), "csv:xyz_quat_wxyz")
    write_pose_csv(tmp_path / "named.csv", WORLD.T_base_flange[:1], "xyz_quat_wxyz", names=["b.png"])
    with pytest.raises(InputError, match="no pose row names image a.png"):
        pair_images_with_poses(str(tmp_path / "*.png"), str(tmp_path / "named.csv"), "csv:xyz_quat_wxyz")


def test_visp_pose_files(tmp_path):
    path = tmp_path / "pose.yaml"
    path.write_text("rows: 6\ncols: 1\ndata:\n  - [0.1]\n  - [-0.2]\n  - [0.3]\n  - [0]\n  - [0]\n"
                    "  - [1.5707963267948966]\n")
    T = read_visp_pose(path)
    assert np.allclose(T[:3, 3], [0.1, -0.2, 0.3]) and np.allclose(T[:3, :3], [[0, -1, 0], [1, 0, 0], [0, 0, 1]])
    path.write_text("rows: 3\ncols: 1\ndata:\n  - [0.1]\n  - [0.2]\n  - [0.3]\n")
    with pytest.raises(InputError, match="not a ViSP pose"):
        read_visp_pose(path)
    path.write_text("data: nothing\n")
    with pytest.raises(InputError, match="not a ViSP pose"):
        read_visp_pose(path)
