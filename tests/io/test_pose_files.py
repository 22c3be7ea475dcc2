"""Robot pose files (CSV in any convention, text matrices, key-value YAML, OpenCV FileStorage, NumPy, ViSP) and the
pairing of images with poses."""

from __future__ import annotations

import csv

import numpy as np
import pytest
import yaml

from helpers import run_cli, write_pose_csv
from selfcal.errors import InputError, InputWarning
from selfcal.geometry import invert_transform, parse_pose_convention, pose_to_transform, transform_to_pose
from selfcal.io.pose_files import (natural_key, pair_images_with_poses, pair_list_with_poses, pose_csv_text,
                                   read_pose_csv, read_poses, read_rowmajor4x4, read_visp_pose)
from selfcal.io.session_file import write_session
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
        read_poses(str(text), "rowmajor5x5")
    assert sorted(["im10.png", "im2.png", "im1.png"], key=natural_key) == ["im1.png", "im2.png", "im10.png"]




def test_images_pair_with_poses_by_sorted_name_or_by_the_image_column(tmp_path):
    for name in ("im10.png", "im2.png", "im1.png"):
        (tmp_path / name).write_bytes(b"")
    poses = WORLD.T_base_flange[:3]
    write_pose_csv(tmp_path / "by_order.csv", poses, "xyz_quat_wxyz")
    images, paired, unit, how = pair_images_with_poses(str(tmp_path / "im*.png"), str(tmp_path / "by_order.csv"),
                                                       "csv:xyz_quat_wxyz")
    assert [p.name for p in images] == ["im1.png", "im2.png", "im10.png"] and unit is None
    assert np.allclose(paired, poses, atol=1e-9) and how.startswith("in order")
    write_pose_csv(tmp_path / "by_name.csv", poses, "xyz_quat_wxyz", names=["im10.png", "im1", "im2.png"])
    _, paired, _, how = pair_images_with_poses(str(tmp_path / "im*.png"), str(tmp_path / "by_name.csv"),
                                               "csv:xyz_quat_wxyz")
    assert np.allclose(paired, poses[[1, 2, 0]], atol=1e-9) and how == "by the 'image' column"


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


# Third-party layouts, read as they are (issue 28): matrices in any order and line layout, the inverse pose, one
# file per image in plain text, key-value YAML, OpenCV FileStorage and NumPy, rounded rotations, the pairings.

POSES = WORLD.T_base_flange[:4]


def _number(value) -> str:
    return repr(float(value))


def _matrix_text(T, layout):
    rows = T if layout.endswith("4x4") else T[:3]
    return rows.T if layout.startswith("col") else rows


@pytest.mark.parametrize("layout", ["rowmajor4x4", "colmajor4x4", "rowmajor3x4", "colmajor3x4"])
def test_text_matrices_in_every_layout_one_per_line_or_over_several(tmp_path, layout):
    one_line = "\n".join(" ".join(f"{v:.12g}" for v in _matrix_text(T, layout).ravel()) for T in POSES)
    (tmp_path / "one.txt").write_text(one_line + "\n")
    blocks = [f"{i}\n" + "\n".join(", ".join(f"{v:.12g}" for v in row) for row in _matrix_text(T, layout))
              for i, T in enumerate(POSES)]
    (tmp_path / "blocks.txt").write_text(f"{len(POSES)}\n" + "\n\n".join(blocks) + "\n")  # a count, then indices
    for name in ("one.txt", "blocks.txt"):
        poses, names, unit = read_poses(str(tmp_path / name), layout)
        assert np.allclose(poses, POSES, atol=1e-9) and names is None and unit is None


def test_a_matrix_in_the_wrong_order_is_refused_naming_the_layouts(tmp_path):
    (tmp_path / "col.txt").write_text(" ".join(f"{v:.12g}" for v in POSES[1].T.ravel()) + "\n")
    with pytest.raises(InputError, match="line 1: the last row of a 4x4 pose.*row- or column-major"):
        read_poses(str(tmp_path / "col.txt"), "rowmajor4x4")


def test_the_inverse_pose_is_a_modifier_of_every_format_and_convention(tmp_path):
    inverse = invert_transform(POSES)
    (tmp_path / "inv.txt").write_text("\n".join(" ".join(map(_number, T.ravel())) for T in inverse) + "\n")
    assert np.allclose(read_poses(str(tmp_path / "inv.txt"), "rowmajor4x4:inverse")[0], POSES, atol=1e-9)
    write_pose_csv(tmp_path / "inv.csv", inverse, "kuka_abc")
    for fmt in ("csv:kuka_abc:inverse", "csv:kuka_abc"):
        poses = read_poses(str(tmp_path / "inv.csv"), fmt, angle_unit="deg")[0]
        assert np.allclose(poses, POSES if fmt.endswith("inverse") else inverse, atol=1e-9)
    convention = parse_pose_convention("xyz_quat_xyzw:inverse")
    assert convention.inverse and convention.kind == "quat_xyzw"
    written = transform_to_pose(POSES[2], convention, degrees=True)
    assert np.allclose(written, transform_to_pose(inverse[2], "xyz_quat_xyzw", degrees=True))
    assert np.allclose(pose_to_transform(written, convention, degrees=True), POSES[2], atol=1e-9)
    with pytest.raises(InputError, match="optionally followed by :inverse"):
        parse_pose_convention("xyz_quat_xyzw:inverted")


def _quat_xyzw(T):
    x, y, z, qx, qy, qz, qw = transform_to_pose(T, "xyz_quat_xyzw", degrees=True)
    return dict(x=x, y=y, z=z, qx=qx, qy=qy, qz=qz, qw=qw)


def test_one_pose_file_per_image_in_every_format_pairs_by_file(tmp_path):
    import json

    for i, T in enumerate(POSES):
        (tmp_path / f"img_{i:04d}.png").write_bytes(b"")
        (tmp_path / f"pose_{i}.txt").write_text("\n".join(" ".join(map(_number, row)) for row in T) + "\n")
        (tmp_path / f"kv_{i}.yaml").write_text("".join(f"{k}: {_number(v)}\n" for k, v in _quat_xyzw(T).items()))
        q = _quat_xyzw(T)
        ros = {"position": {k: q[k] for k in "xyz"}, "orientation": {k: q["q" + k] for k in "xyzw"}}
        (tmp_path / f"ros_{i}.json").write_text(json.dumps(ros))
        data = ", ".join(map(_number, T.ravel()))
        (tmp_path / f"cv_{i}.yml").write_text(f"%YAML:1.0\n---\nT_base_flange: !!opencv-matrix\n   rows: 4\n"
                                              f"   cols: 4\n   dt: d\n   data: [ {data} ]\n")
        np.savez(tmp_path / f"np_{i}.npz", pose=T)
    for source, fmt in (("pose_*.txt", "rowmajor4x4"), ("kv_*.yaml", "yaml:xyz_quat_xyzw"),
                        ("ros_*.json", "yaml:xyz_quat_xyzw"), ("cv_*.yml", "opencv_yaml"), ("np_*.npz", "npz"),
                        ("np_*.npz", "npz:pose")):
        images, poses, _, how = pair_images_with_poses(str(tmp_path / "img_*.png"), str(tmp_path / source), fmt)
        assert np.allclose(poses, POSES, atol=1e-9), source
        assert how == "by the pose files' names", (source, how)


def test_opencv_storage_and_npz_with_rotation_and_translation_or_many_poses(tmp_path):
    from scipy.spatial.transform import Rotation

    T = POSES[1]
    rvec = ", ".join(map(_number, Rotation.from_matrix(T[:3, :3]).as_rotvec()))
    t = ", ".join(map(_number, T[:3, 3]))
    (tmp_path / "rt.yml").write_text(f"%YAML:1.0\nrvec: !!opencv-matrix\n   rows: 3\n   cols: 1\n   dt: d\n"
                                     f"   data: [ {rvec} ]\ntvec: !!opencv-matrix\n   rows: 3\n   cols: 1\n"
                                     f"   dt: d\n   data: [ {t} ]\n")
    assert np.allclose(read_poses(str(tmp_path / "rt.yml"), "opencv_yaml:rvec,tvec")[0], T[None], atol=1e-9)
    with pytest.raises(InputError, match="cannot tell which array is the pose.*npz:KEY or opencv_yaml:R,t"):
        read_poses(str(tmp_path / "rt.yml"), "opencv_yaml")
    np.savez(tmp_path / "all.npz", T_base_flange=POSES, stamps=np.arange(4.0))
    assert np.allclose(read_poses(str(tmp_path / "all.npz"), "npz")[0], POSES, atol=1e-9)
    np.savez(tmp_path / "split.npz", R=T[:3, :3], t=T[:3, 3])
    assert np.allclose(read_poses(str(tmp_path / "split.npz"), "npz")[0], T[None], atol=1e-9)
    (tmp_path / "junk.npz").write_bytes(b"not numpy")
    with pytest.raises(InputError, match="junk.npz: not a NumPy"):
        read_poses(str(tmp_path / "junk.npz"), "npz")


def test_rotations_printed_with_few_digits_are_repaired_with_one_warning_and_wrong_ones_refused(tmp_path):
    turned = WORLD.T_base_flange[-4:]  # rotations whose entries are not 0 and 1
    (tmp_path / "rounded.txt").write_text("\n".join(" ".join(f"{v:.4f}" for v in T.ravel()) for T in turned) + "\n")
    with pytest.warns(InputWarning, match=r"rounded.txt: 4 rotation matrices not quite orthonormal .* replaced by "
                                          r"the nearest rotation; entries changed by up to") as caught:
        poses = read_poses(str(tmp_path / "rounded.txt"), "rowmajor4x4")[0]
    assert len(caught) == 1 and np.allclose(poses[:, :3, :3], turned[:, :3, :3], atol=2e-4)
    wrong = POSES[0].copy()
    wrong[:3, :3] *= 1.1
    (tmp_path / "wrong.txt").write_text(" ".join(map(_number, wrong.ravel())) + "\n")
    with pytest.raises(InputError, match="not a rotation matrix"):
        read_poses(str(tmp_path / "wrong.txt"), "rowmajor4x4")


def test_the_station_column_pairs_by_name_or_says_it_names_no_image(tmp_path):
    for name in ("s03", "s01", "s02"):
        (tmp_path / f"{name}.png").write_bytes(b"")
    (tmp_path / "plan.csv").write_text(pose_csv_text(["s02", "s03", "s01"], POSES[:3], "kuka_abc", degrees=True))
    _, poses, _, how = pair_images_with_poses(str(tmp_path / "s*.png"), str(tmp_path / "plan.csv"), "csv:kuka_abc",
                                              angle_unit="deg")
    assert how == "by the 'station' column" and np.allclose(poses, POSES[[2, 0, 1]], atol=1e-9)
    (tmp_path / "other.csv").write_text(pose_csv_text(["a", "b", "c"], POSES[:3], "kuka_abc", degrees=True))
    _, poses, _, how = pair_images_with_poses(str(tmp_path), str(tmp_path / "other.csv"), "csv:kuka_abc",
                                              angle_unit="deg")  # a folder as --images
    assert how.startswith("in order") and "name none of the images" in how and np.allclose(poses, POSES[:3])
    (tmp_path / "some.csv").write_text(pose_csv_text(["s01", "b", "c"], POSES[:3], "kuka_abc", degrees=True))
    with pytest.raises(InputError, match="2 of 3 images have no pose named after them in the 'station' column"):
        pair_images_with_poses(str(tmp_path / "*.png"), str(tmp_path / "some.csv"), "csv:kuka_abc", angle_unit="deg")


@pytest.mark.parametrize("delimiter", [";", "\t"])
def test_semicolon_and_tab_separated_csv(tmp_path, delimiter):
    text = pose_csv_text(["a", "b"], POSES[:2], "xyz_quat_wxyz", degrees=True).replace(",", delimiter)
    (tmp_path / "poses.csv").write_text(text)
    poses, names = read_pose_csv(tmp_path / "poses.csv", "xyz_quat_wxyz", degrees=True)
    assert names == ["a", "b"] and np.allclose(poses, POSES[:2], atol=1e-8)


def test_a_list_file_pairs_each_image_with_its_pose_file(tmp_path):
    lines = []
    for i, T in enumerate(POSES[:3]):
        (tmp_path / f"frame{i}.jpg").write_bytes(b"")
        (tmp_path / f"p{2 - i}.yaml").write_text("".join(f"{k}: {_number(v)}\n" for k, v in _quat_xyzw(T).items()))
        lines.append(f"frame{i}.jpg p{2 - i}.yaml")
    (tmp_path / "list.txt").write_text("# image pose\n" + "\n".join(lines) + "\n")
    images, poses, _, how = pair_list_with_poses(tmp_path / "list.txt", "yaml:xyz_quat_xyzw")
    assert [p.name for p in images] == ["frame0.jpg", "frame1.jpg", "frame2.jpg"]
    assert np.allclose(poses, POSES[:3], atol=1e-9) and how.startswith("by the list")
    (tmp_path / "bad.txt").write_text("frame0.jpg missing.yaml\n")
    with pytest.raises(InputError, match="bad.txt: line 1: no file .*missing.yaml"):
        pair_list_with_poses(tmp_path / "bad.txt", "yaml:xyz_quat_xyzw")


def test_a_session_of_rounded_matrices_solves_with_one_warning_line(tmp_path):
    session = WORLD.to_session(rng=np.random.default_rng(0), image_noise_px=0.3)
    write_session(session, tmp_path / "s.yaml", pose_convention="matrix")
    data = yaml.safe_load((tmp_path / "s.yaml").read_text())
    for station in data["stations"]:
        station["flange_pose"] = [round(v, 4) if abs(v) <= 1 else v for v in station["flange_pose"]]
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(data))
    code, _, err = run_cli("solve", tmp_path / "s.yaml", "--pixel-noise", "0.3", "--no-validate")
    warning = [line for line in err.splitlines() if line.startswith("selfcal: warning:")]
    assert code == 0 and len(warning) == 1, err
    assert "rotation matrices not quite orthonormal" in warning[0] and "s.yaml" in warning[0]


def test_a_yaml_list_of_image_and_pose_pairs_beside_other_settings(tmp_path):
    """ROS-Industrial's industrial_calibration layout: cal_data.yaml lists {image, pose} under 'data', beside its
    own settings; each pose file x, y, z, qx, qy, qz, qw with keys in any order."""
    (tmp_path / "images").mkdir()
    (tmp_path / "poses").mkdir()
    entries = []
    for i, T in enumerate(POSES[:3]):
        (tmp_path / "images" / f"{i}.png").write_bytes(b"")
        items = list(_quat_xyzw(T).items())[::-1]
        (tmp_path / "poses" / f"{i}.yaml").write_text("".join(f"{k}: {_number(v)}\n" for k, v in items))
        entries.append({"pose": f"poses/{i}.yaml", "image": f"images/{i}.png"})
    data = {"data": entries, "camera_mount_to_camera_guess": {"x": 0.1}, "static_camera": True}
    (tmp_path / "cal_data.yaml").write_text(yaml.safe_dump(data))
    images, poses, _, how = pair_list_with_poses(tmp_path / "cal_data.yaml", "yaml:xyz_quat_xyzw")
    assert [p.name for p in images] == ["0.png", "1.png", "2.png"] and np.allclose(poses, POSES[:3], atol=1e-9)
    data["other_list"] = [1, 2]
    (tmp_path / "two.yaml").write_text(yaml.safe_dump(data))
    with pytest.raises(InputError, match="two.yaml: expected a list of"):
        pair_list_with_poses(tmp_path / "two.yaml", "yaml:xyz_quat_xyzw")
