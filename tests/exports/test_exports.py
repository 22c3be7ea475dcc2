"""Every export format read back by the library that consumes it (or checked against the format's published
example), with the same numbers: OpenCV's FileStorage, ROS's camera_calibration_parsers and mrcal (Debian's
python3-camera-calibration-parsers and python3-mrcal, in the system Python, where installed), pytransform3d's
URDF kinematics, and the argument grammar of tf2_ros' static_transform_publisher."""

from __future__ import annotations

import argparse
import ast
import json
import shlex
import subprocess
import xml.etree.ElementTree as ElementTree
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

from helpers import run_cli
from selfcal.camera import Distortion, DistortionModel, Intrinsics
from selfcal.errors import InputError
from selfcal.exports import FORMATS, ExportOptions, export
from selfcal.geometry import make_transform
from selfcal.io.pose_files import read_pose_csv
from selfcal.io.result_file import load_result, result_to_dict, save_result
from selfcal.session import Setup
from selfcal.result import Calibration, Uncertainty, Verdict

SYSTEM_PYTHON = Path("/usr/bin/python3")
#: The camera_link -> camera_optical_frame joint every ROS camera description has (REP 103).
OPTICAL_JOINT_RPY = "-1.5707963267948966 0 -1.5707963267948966"


def make_calibration(**changes) -> Calibration:
    """A calibration with distortion and a general mount, in millimetres, built directly (not solved)."""
    rotation = Rotation.from_rotvec([0.3, -1.1, 0.4]).as_matrix()
    names = ("fu", "fv", "u0", "v0", "k1", "k2", "rotation_x_deg", "rotation_y_deg", "rotation_z_deg",
             "translation_x", "translation_y", "translation_z")
    calibration = Calibration(
        method="refined", intrinsics=Intrinsics(812.5, 809.25, 0.0, 331.75, 244.5),
        T_mount_camera=make_transform(rotation, [31.5, -12.25, 87.0]), length_unit="mm", reference="s0",
        motion_groups={"translations": ("t1", "t2", "t3"), "rotations": (), "general": ("g1", "g2"), "repeats": ()},
        distortion=Distortion(DistortionModel.K1K2, k1=-0.21, k2=0.083),
        uncertainty=Uncertainty(names, np.diag(np.linspace(0.1, 1.2, len(names))) ** 2, 10.0),
        verdict=Verdict.GOOD, image_size=(640, 480), point_names=("a", "b"), session_source="cell.yaml")
    return replace(calibration, **changes)


@pytest.fixture()
def calibration():
    return make_calibration()


def T_metres(calibration: Calibration) -> np.ndarray:
    T = calibration.T_mount_camera.copy()
    T[:3, 3] /= 1000.0
    return T


def system_python_with(module: str) -> Path:
    """The system Python when it has ``module`` (Debian's ROS and mrcal packages install there), else skip."""
    if not SYSTEM_PYTHON.exists():
        pytest.skip("no system Python at /usr/bin/python3")
    found = subprocess.run([str(SYSTEM_PYTHON), "-c", f"import {module}"], capture_output=True)
    if found.returncode:
        pytest.skip(f"the system Python has no {module} (apt-get install python3-{module.replace('_', '-')})")
    return SYSTEM_PYTHON


def run_system_python(module: str, code: str) -> dict:
    done = subprocess.run([str(system_python_with(module)), "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.splitlines()[-1])


def quaternion_to_matrix_xyzw(q) -> np.ndarray:
    x, y, z, w = q
    from pytransform3d.rotations import matrix_from_quaternion  # an independent implementation, (w, x, y, z)

    return matrix_from_quaternion([w, x, y, z])


# ---- OpenCV ---------------------------------------------------------------------------------------------------

@pytest.mark.needs_cv2
@pytest.mark.parametrize("unit, scale", [(None, 1.0), ("m", 1e-3)])
def test_opencv_yaml_reads_back_with_cv2_filestorage(tmp_path, calibration, unit, scale):
    import cv2

    path = tmp_path / "camera.yaml"
    path.write_text(export(calibration, "opencv-yaml", ExportOptions(length_unit=unit)))
    storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    assert storage.isOpened()
    np.testing.assert_allclose(storage.getNode("camera_matrix").mat(), calibration.K, rtol=1e-11)
    np.testing.assert_allclose(storage.getNode("distortion_coefficients").mat().ravel(), [-0.21, 0.083, 0, 0, 0])
    assert (int(storage.getNode("image_width").real()), int(storage.getNode("image_height").real())) == (640, 480)
    np.testing.assert_allclose(storage.getNode("R_cam2gripper").mat(), calibration.T_flange_camera[:3, :3],
                               atol=1e-11)
    np.testing.assert_allclose(storage.getNode("t_cam2gripper").mat().ravel(),
                               calibration.T_flange_camera[:3, 3] * scale, rtol=1e-11)
    assert storage.getNode("length_unit").string() == (unit or "mm")


@pytest.mark.needs_cv2
def test_to_opencv_projects_like_cv2(calibration):
    import cv2

    opencv = calibration.to_opencv()
    points_camera = np.array([[0.1, -0.05, 1.0], [-0.3, 0.2, 0.8], [0.02, 0.01, 2.0]])
    expected, _ = cv2.projectPoints(points_camera, np.zeros(3), np.zeros(3), opencv.camera_matrix, opencv.dist_coeffs)
    from selfcal.camera import project

    np.testing.assert_allclose(project(calibration.K, calibration.distortion, np.eye(4), points_camera),
                               expected.reshape(-1, 2), atol=1e-9)
    np.testing.assert_allclose(opencv.R_cam2gripper @ [0, 0, 1], calibration.T_flange_camera[:3, 2])
    assert opencv.t_cam2gripper.shape == (3, 1) and opencv.image_size == (640, 480)


# ---- ROS ------------------------------------------------------------------------------------------------------

def test_camera_info_reads_back_with_camera_calibration_parsers(tmp_path, calibration):
    path = tmp_path / "camera_info.yaml"
    path.write_text(export(calibration, "ros-camera-info", ExportOptions(camera_name="wrist")))
    info = run_system_python("camera_calibration_parsers", (
        "import json, camera_calibration_parsers as p\n"
        f"name, info = p.readCalibration({str(path)!r})\n"
        "print(json.dumps({'name': name, 'width': info.width, 'height': info.height, 'model': info.distortion_model,"
        " 'K': list(info.K), 'D': list(info.D), 'R': list(info.R), 'P': list(info.P)}))\n"))
    assert info["name"] == "wrist" and (info["width"], info["height"]) == (640, 480)
    assert info["model"] == "plumb_bob"
    np.testing.assert_allclose(info["K"], calibration.K.ravel(), rtol=1e-11)
    np.testing.assert_allclose(info["D"], [-0.21, 0.083, 0, 0, 0])
    np.testing.assert_allclose(info["R"], np.eye(3).ravel())
    np.testing.assert_allclose(np.reshape(info["P"], (3, 4))[:, :3], calibration.K, rtol=1e-11)


def test_camera_info_has_the_published_layout(calibration):
    """The fields and shapes of camera_calibration_parsers' YAML (its parse_yml.cpp writes these keys)."""
    data = yaml.safe_load(export(calibration, "ros-camera-info"))
    assert set(data) == {"image_width", "image_height", "camera_name", "camera_matrix", "distortion_model",
                         "distortion_coefficients", "rectification_matrix", "projection_matrix"}
    shapes = {"camera_matrix": (3, 3), "distortion_coefficients": (1, 5), "rectification_matrix": (3, 3),
              "projection_matrix": (3, 4)}
    for key, (rows, cols) in shapes.items():
        assert (data[key]["rows"], data[key]["cols"]) == (rows, cols) and len(data[key]["data"]) == rows * cols


def ros2_static_transform(arguments: list[str]) -> tuple[str, str, np.ndarray]:
    """Parse tf2_ros' ROS 2 static_transform_publisher arguments (--x ... --qw, --frame-id, --child-frame-id)."""
    parser = argparse.ArgumentParser()
    for name in ("x", "y", "z", "qx", "qy", "qz"):
        parser.add_argument(f"--{name}", type=float, default=0.0)
    parser.add_argument("--qw", type=float, default=1.0)
    parser.add_argument("--frame-id", required=True)
    parser.add_argument("--child-frame-id", required=True)
    a = parser.parse_args(arguments)
    return a.frame_id, a.child_frame_id, make_transform(quaternion_to_matrix_xyzw([a.qx, a.qy, a.qz, a.qw]),
                                                        [a.x, a.y, a.z])


def ros1_static_transform(arguments: list[str]) -> tuple[str, str, np.ndarray]:
    """tf2_ros' ROS 1 form: x y z qx qy qz qw frame_id child_frame_id."""
    assert len(arguments) == 9
    values = [float(v) for v in arguments[:7]]
    return arguments[7], arguments[8], make_transform(quaternion_to_matrix_xyzw(values[3:]), values[:3])


def test_ros_tf_message_and_both_command_lines_give_the_hand_eye(calibration):
    text = export(calibration, "ros-tf", ExportOptions(parent="flange", child="cam_optical"))
    data = yaml.safe_load(text)
    assert data["header"]["frame_id"] == "flange" and data["child_frame_id"] == "cam_optical"
    t, q = data["transform"]["translation"], data["transform"]["rotation"]
    T = make_transform(quaternion_to_matrix_xyzw([q["x"], q["y"], q["z"], q["w"]]), [t["x"], t["y"], t["z"]])
    np.testing.assert_allclose(T, T_metres(calibration), atol=1e-10)
    ros2 = next(line for line in text.splitlines() if "ros2 run tf2_ros static_transform_publisher" in line)
    ros1 = next(line for line in text.splitlines() if "rosrun tf2_ros static_transform_publisher" in line)
    for parse, line in ((ros2_static_transform, ros2), (ros1_static_transform, ros1)):
        parent, child, T = parse(shlex.split(line.split("static_transform_publisher", 1)[1]))
        assert (parent, child) == ("flange", "cam_optical")
        np.testing.assert_allclose(T, T_metres(calibration), atol=1e-10)


def urdf_transform(snippet: str, parent: str, child: str, extra: str = "") -> np.ndarray:
    """``T_parent_child`` of a URDF joint snippet by pytransform3d's URDF kinematics."""
    from pytransform3d.urdf import UrdfTransformManager

    links = {parent, child} | set(__import__("re").findall(r'link name="([^"]+)"', extra))
    robot = (f'<robot name="cell">{"".join(f"<link name={chr(34)}{n}{chr(34)}/>" for n in sorted(links))}'
             f"{snippet}{extra}</robot>")
    manager = UrdfTransformManager()
    manager.load_urdf(robot)
    return manager.get_transform(child, parent)


def test_urdf_joint_gives_the_hand_eye(calibration):
    np.testing.assert_allclose(urdf_transform(export(calibration, "urdf"), "tool0", "camera_optical_frame"),
                               T_metres(calibration), atol=1e-10)


def test_mount_frame_plus_the_drivers_optical_joint_gives_the_optical_frame(calibration):
    """--mount-frame exports tool0 -> camera_link; a camera description's own camera_link -> optical joint
    (rpy -pi/2 0 -pi/2) then puts the optical frame where selfcal found it."""
    snippet = export(calibration, "urdf", ExportOptions(mount_frame=True))
    optical_joint = ('<link name="camera_optical_frame"/><joint name="optical" type="fixed"><parent link="camera_link"/>'
                     f'<child link="camera_optical_frame"/><origin xyz="0 0 0" rpy="{OPTICAL_JOINT_RPY}"/></joint>')
    T = urdf_transform(snippet, "tool0", "camera_link", optical_joint)
    from pytransform3d.urdf import UrdfTransformManager

    manager = UrdfTransformManager()
    manager.load_urdf(f'<robot name="cell"><link name="tool0"/><link name="camera_link"/>{snippet}{optical_joint}</robot>')
    np.testing.assert_allclose(manager.get_transform("camera_optical_frame", "tool0"), T_metres(calibration),
                               atol=1e-10)
    assert not np.allclose(T, T_metres(calibration), atol=1e-3)


def test_easy_handeye_file_loads_as_its_from_dict_reads_it(calibration):
    """easy_handeye's HandeyeCalibration.from_dict: HandeyeCalibrationParameters(**parameters) and the
    transformation's x y z qx qy qz qw (the effector frame to the tracking base frame)."""
    data = yaml.safe_load(export(calibration, "easy-handeye"))
    assert set(data) == {"parameters", "transformation"}
    assert set(data["parameters"]) == {"namespace", "move_group_namespace", "move_group", "eye_on_hand",
                                       "robot_base_frame", "robot_effector_frame", "tracking_base_frame",
                                       "tracking_marker_frame"}
    assert data["parameters"]["eye_on_hand"] is True
    assert data["parameters"]["robot_effector_frame"] == "tool0"
    tr = data["transformation"]
    T = make_transform(quaternion_to_matrix_xyzw([tr["qx"], tr["qy"], tr["qz"], tr["qw"]]), [tr["x"], tr["y"], tr["z"]])
    np.testing.assert_allclose(T, T_metres(calibration), atol=1e-10)


def key_tree(value):
    return {k: key_tree(v) for k, v in value.items()} if isinstance(value, dict) else type(value).__name__


def test_easy_handeye2_calib_has_the_layout_of_its_published_example(calibration):
    """The key tree of easy_handeye2's tests/data/easy_handeye2_demo_eih.calib (eye_in_hand)."""
    published = {"parameters": {"name": "str", "calibration_type": "str", "robot_base_frame": "str",
                                "robot_effector_frame": "str", "tracking_base_frame": "str",
                                "tracking_marker_frame": "str", "freehand_robot_movement": "bool",
                                "move_group_namespace": "str", "move_group": "str"},
                 "transform": {"translation": {"x": "float", "y": "float", "z": "float"},
                               "rotation": {"x": "float", "y": "float", "z": "float", "w": "float"}}}
    data = yaml.safe_load(export(calibration, "easy-handeye2"))
    assert key_tree(data) == published and data["parameters"]["calibration_type"] == "eye_in_hand"
    t, q = data["transform"]["translation"], data["transform"]["rotation"]
    T = make_transform(quaternion_to_matrix_xyzw([q["x"], q["y"], q["z"], q["w"]]), [t["x"], t["y"], t["z"]])
    np.testing.assert_allclose(T, T_metres(calibration), atol=1e-10)


def test_moveit2_launch_file_is_python_with_the_static_transform(calibration):
    tree = ast.parse(export(calibration, "moveit"))
    call = next(node for node in ast.walk(tree) if isinstance(node, ast.Call) and getattr(node.func, "id", "") == "Node")
    keywords = {k.arg: k.value for k in call.keywords}
    assert ast.literal_eval(keywords["package"]) == "tf2_ros"
    assert ast.literal_eval(keywords["executable"]) == "static_transform_publisher"
    parent, child, T = ros2_static_transform(ast.literal_eval(keywords["arguments"]))
    assert (parent, child) == ("tool0", "camera_optical_frame")
    np.testing.assert_allclose(T, T_metres(calibration), atol=1e-10)


def test_moveit1_launch_file_is_xml_with_the_static_transform(calibration):
    node = ElementTree.fromstring(export(calibration, "moveit1")).find("node")
    assert node.get("pkg") == "tf2_ros" and node.get("type") == "static_transform_publisher"
    parent, child, T = ros1_static_transform(node.get("args").split())
    assert (parent, child) == ("tool0", "camera_optical_frame")
    np.testing.assert_allclose(T, T_metres(calibration), atol=1e-10)


# ---- kalibr, mrcal, controllers -------------------------------------------------------------------------------

def test_kalibr_camchain_has_the_layout_of_its_published_example(calibration):
    """The fields of cam0 in kalibr's wiki example camchain (pinhole, radtan: fu fv pu pv, k1 k2 r1 r2)."""
    data = yaml.safe_load(export(calibration, "kalibr"))
    cam = data["cam0"]
    assert set(cam) == {"camera_model", "intrinsics", "distortion_model", "distortion_coeffs", "resolution",
                        "rostopic"}
    assert (cam["camera_model"], cam["distortion_model"]) == ("pinhole", "radtan")
    np.testing.assert_allclose(cam["intrinsics"], [812.5, 809.25, 331.75, 244.5])
    np.testing.assert_allclose(cam["distortion_coeffs"], [-0.21, 0.083, 0, 0])
    assert cam["resolution"] == [640, 480]


def test_formats_without_skew_refuse_a_visible_skew(calibration):
    skewed = replace(calibration, intrinsics=replace(calibration.intrinsics, skew=0.5))
    for name in ("kalibr", "mrcal"):
        with pytest.raises(InputError, match="skew"):
            export(skewed, name)
    tiny = replace(calibration, intrinsics=replace(calibration.intrinsics, skew=0.001))
    assert "intrinsics" in export(tiny, "kalibr")


@pytest.mark.needs_cv2
def test_mrcal_reads_the_cameramodel_and_projects_like_opencv(tmp_path, calibration):
    import cv2

    path = tmp_path / "camera.cameramodel"
    path.write_text(export(calibration, "mrcal"))
    points = [[0.1, -0.05, 1.0], [-0.3, 0.2, 0.8], [0.25, 0.15, 0.6]]
    read = run_system_python("mrcal", (
        "import json, numpy as np, mrcal\n"
        f"m = mrcal.cameramodel({str(path)!r})\n"
        "lens, intrinsics = m.intrinsics()\n"
        f"pixels = mrcal.project(np.array({points!r}), lens, intrinsics)\n"
        "print(json.dumps({'lens': lens, 'size': m.imagersize().tolist(), 'Rt': m.extrinsics_Rt_fromref().tolist(),"
        " 'pixels': pixels.tolist()}))\n"))
    assert read["lens"] == "LENSMODEL_OPENCV4" and read["size"] == [640, 480]
    opencv = calibration.to_opencv()
    expected, _ = cv2.projectPoints(np.array(points), np.zeros(3), np.zeros(3), opencv.camera_matrix, opencv.dist_coeffs)
    np.testing.assert_allclose(read["pixels"], expected.reshape(-1, 2), atol=1e-6)
    Rt = np.array(read["Rt"])  # mrcal's Rt_cam_ref: rotation rows then the translation, ref = the flange
    T_camera_flange = np.linalg.inv(T_metres(calibration))
    np.testing.assert_allclose(Rt[:3], T_camera_flange[:3, :3], atol=1e-10)
    np.testing.assert_allclose(Rt[3], T_camera_flange[:3, 3], atol=1e-10)


def test_mrcal_cameramodel_is_a_python_literal(calibration):
    body = "\n".join(line for line in export(calibration, "mrcal").splitlines() if not line.startswith("#"))
    model = ast.literal_eval(body)
    assert model["lensmodel"] == "LENSMODEL_OPENCV4" and len(model["intrinsics"]) == 8
    assert model["imagersize"] == [640, 480] and len(model["extrinsics"]) == 6


@pytest.mark.parametrize("convention, degrees, unit", [("kuka_abc", True, None), ("ur_rotvec", False, "m"),
                                                        ("xyz_quat_wxyz", True, "mm"), ("fanuc_wpr", True, None)])
def test_pose_export_reads_back_in_its_convention(tmp_path, calibration, convention, degrees, unit):
    path = tmp_path / "tool.csv"
    path.write_text(export(calibration, f"pose:{convention}", ExportOptions(length_unit=unit)))
    (T,), _ = read_pose_csv(path, convention, degrees=degrees)
    expected = calibration.T_flange_camera.copy()
    expected[:3, 3] /= 1000.0 if unit == "m" else 1.0
    np.testing.assert_allclose(T, expected, atol=1e-6)


# ---- what an export refuses, flags and states ------------------------------------------------------------------

def test_every_format_states_the_verdict_and_the_standard_errors(calibration):
    for name in [*FORMATS, "pose:kuka_abc"]:
        text = export(calibration, name)
        if name.startswith("pose:"):
            continue  # a CSV row: no comments
        assert "verdict: good" in text and "standard errors: fu 0.1" in text, name


def test_a_failed_calibration_is_refused_unless_forced(calibration):
    failed = replace(calibration, verdict=Verdict.FAILED, verdict_reasons=("the hand-eye translation is 3 m",))
    with pytest.raises(InputError, match="verdict is failed .*--force"):
        export(failed, "ros-tf")
    assert "verdict: failed (the hand-eye translation is 3 m)" in export(failed, "ros-tf", ExportOptions(force=True))


def test_unknown_formats_and_units_are_refused(calibration):
    with pytest.raises(InputError, match="unknown export format 'ros'"):
        export(calibration, "ros")
    with pytest.raises(InputError, match="pose convention"):
        export(calibration, "pose:kuka")
    with pytest.raises(InputError, match="metres by definition"):
        export(calibration, "urdf", ExportOptions(length_unit="mm"))
    for name in ("opencv-yaml", "mrcal"):
        with pytest.raises(InputError, match="--mount-frame: .* optical frame"):
            export(calibration, name, ExportOptions(mount_frame=True))


# ---- result files and the command line --------------------------------------------------------------------------

def test_a_result_file_round_trips(tmp_path, calibration):
    path = tmp_path / "result.json"
    save_result(calibration, path)
    loaded = load_result(path)
    assert result_to_dict(loaded, session="cell.yaml") == result_to_dict(calibration, session="cell.yaml")
    data = json.loads(path.read_text())
    assert data["T_flange_camera_xyz_quat_xyzw"]["quaternion_xyzw"][3] > 0
    assert data["distortion"]["opencv"] == [-0.21, 0.083, 0.0, 0.0, 0.0] and data["image_size"] == [640, 480]
    assert data["selfcal_version"] and data["session_sha256"] is None  # cell.yaml does not exist here


def test_a_result_of_selfcal_0_1_still_loads_and_exports_what_it_can(tmp_path, calibration):
    data = result_to_dict(calibration)
    for key in ("image_size", "selfcal_version", "session_sha256", "T_flange_camera_xyz_quat_xyzw", "point_names",
                "warning_kinds"):
        del data[key]
    del data["distortion"]["opencv"]
    del data["covariance"]["condition"]
    path = tmp_path / "old.json"
    path.write_text(json.dumps(data))
    old = load_result(path)
    np.testing.assert_allclose(old.T_flange_camera, calibration.T_flange_camera)
    assert "translation" in export(old, "ros-tf")
    with pytest.raises(InputError, match="needs the image size"):
        export(old, "opencv-yaml")


def test_export_command_writes_ros2_and_opencv_from_solve_json(tmp_path):
    session = tmp_path / "rich.yaml"
    assert run_cli("simulate", "--scene", "rich", "--image-noise", "0.3", "--out", session)[0] == 0
    code, out, err = run_cli("solve", session, "--json", "--pixel-noise", "0.3")
    assert code == 0, err
    result = tmp_path / "rich.result.json"
    result.write_text(out)
    truth = json.loads((tmp_path / "rich.truth.json").read_text())
    code, out, err = run_cli("export", result, "--to", "ros-tf")
    assert code == 0, err
    ros2 = next(line for line in out.splitlines() if "ros2 run" in line)
    _, _, T = ros2_static_transform(shlex.split(ros2.split("static_transform_publisher", 1)[1]))
    T_truth = np.array(truth["T_flange_camera"])
    assert np.degrees(Rotation.from_matrix(T[:3, :3].T @ T_truth[:3, :3]).magnitude()) < 0.5
    assert np.linalg.norm(T[:3, 3] * 1000 - T_truth[:3, 3]) < 5  # mm
    target = tmp_path / "camera.yaml"
    assert run_cli("export", result, "--to", "opencv-yaml", "--out", target)[0] == 0
    assert "camera_matrix: !!opencv-matrix" in target.read_text()
    for name in ("--units", "--length-unit"):  # --units as in extract, plan and simulate; the old name still works
        code, out, err = run_cli("export", result, "--to", "opencv-yaml", name, "m")
        assert code == 0 and 'length_unit: "m"' in out, (name, err)


@pytest.mark.parametrize("arguments, message", [
    (["--to", "urdf"], "not a selfcal-result/1 file"),
    (["--to", "ros-tf", "--child", "my camera"], "--child: 'my camera' is not a ROS name"),
    (["--to", "nope"], "unknown export format"),
])
def test_export_command_errors_are_one_line(tmp_path, arguments, message):
    path = tmp_path / "session.json"
    path.write_text(json.dumps({"format": "selfcal-session/1"}))
    if "--child" in arguments:
        save_result(make_calibration(), path)
    code, out, err = run_cli("export", path, *arguments)
    assert code == 2 and message in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_a_file_of_several_results_is_refused(tmp_path):
    line = json.dumps(result_to_dict(make_calibration()))
    path = tmp_path / "two.json"
    path.write_text(line + "\n" + line + "\n")
    with pytest.raises(InputError, match="holds 2 results"):
        load_result(path)


def test_a_poor_calibration_is_exported_with_a_note(tmp_path):
    path = tmp_path / "poor.json"
    save_result(make_calibration(verdict=Verdict.POOR, verdict_reasons=("fu is known to 2 %",)), path)
    code, out, err = run_cli("export", path, "--to", "urdf")
    assert code == 0 and "<!-- verdict: poor (fu is known to 2 %) -->" in out
    assert "verdict is poor (fu is known to 2 %); exported, and said so in the file" in err


@pytest.fixture()
def fixed_camera(calibration):
    """The same numbers as an eye-to-hand calibration: T_mount_camera is then T_base_camera."""
    return replace(calibration, setup=Setup.EYE_TO_HAND,
                   T_mount_camera=calibration.T_mount_camera @ make_transform(np.eye(3), [0.0, 0.0, 1500.0]))


@pytest.mark.needs_cv2
def test_an_eye_to_hand_opencv_yaml_holds_cam2base(tmp_path, fixed_camera):
    """cv2.calibrateHandEye's eye-to-hand output names (its documentation: the inverted gripper poses in,
    R_cam2base and t_cam2base out)."""
    import cv2

    path = tmp_path / "camera.yaml"
    path.write_text(export(fixed_camera, "opencv-yaml"))
    storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    np.testing.assert_allclose(storage.getNode("R_cam2base").mat(), fixed_camera.T_base_camera[:3, :3], atol=1e-11)
    np.testing.assert_allclose(storage.getNode("t_cam2base").mat().ravel(), fixed_camera.T_base_camera[:3, 3],
                               rtol=1e-11)
    assert storage.getNode("R_cam2gripper").empty()


def test_eye_to_hand_ros_exports_hang_the_camera_on_the_base(fixed_camera):
    tf_data = yaml.safe_load(export(fixed_camera, "ros-tf"))
    assert tf_data["header"]["frame_id"] == "base_link"
    t, q = tf_data["transform"]["translation"], tf_data["transform"]["rotation"]
    T = make_transform(quaternion_to_matrix_xyzw([q["x"], q["y"], q["z"], q["w"]]), [t["x"], t["y"], t["z"]])
    np.testing.assert_allclose(T, T_metres(fixed_camera), atol=1e-10)
    assert abs(T[2, 3] - fixed_camera.T_base_camera[2, 3] / 1000) < 1e-12
    np.testing.assert_allclose(urdf_transform(export(fixed_camera, "urdf"), "base_link", "camera_optical_frame"),
                               T_metres(fixed_camera), atol=1e-10)
    handeye = yaml.safe_load(export(fixed_camera, "easy-handeye"))["parameters"]
    assert handeye["eye_on_hand"] is False and handeye["namespace"] == "/selfcal_eye_on_base/"
    assert (handeye["robot_base_frame"], handeye["robot_effector_frame"]) == ("base_link", "tool0")
    handeye2 = yaml.safe_load(export(fixed_camera, "easy-handeye2"))
    assert handeye2["parameters"]["calibration_type"] == "eye_on_base"
    assert key_tree(handeye2) == key_tree(yaml.safe_load(export(make_calibration(), "easy-handeye2")))
    launch = export(fixed_camera, "moveit")
    assert '""" EYE-TO-HAND: base_link -> camera_optical_frame """' in launch
    keywords = {k.arg: k.value for node in ast.walk(ast.parse(launch)) if isinstance(node, ast.Call)
                and getattr(node.func, "id", "") == "Node" for k in node.keywords}
    parent, child, T = ros2_static_transform(ast.literal_eval(keywords["arguments"]))
    assert parent == "base_link"
    np.testing.assert_allclose(T, T_metres(fixed_camera), atol=1e-10)
    assert "the transform below is its pose in the robot's base frame" in export(fixed_camera, "mrcal")
    assert "along the base frame's x y z" in export(fixed_camera, "ros-tf")


@pytest.mark.parametrize("format_name", ["ros-tf", "ros-camera-info", "easy-handeye", "easy-handeye2", "kalibr",
                                         "opencv-yaml"])
def test_tiny_numbers_stay_numbers_in_every_yaml_reader(format_name):
    """PyYAML (YAML 1.1) reads ``1e-05`` as a string: every exported number carries a decimal point."""
    import yaml

    from selfcal.exports import export
    from selfcal.exports.common import ExportOptions

    T = make_calibration().T_mount_camera.copy()
    T[:3, 3] = [0.01, -3e-297, 87.0]  # mm: 1e-05 m and 3e-300 m
    calibration = make_calibration(T_mount_camera=T, distortion=Distortion(DistortionModel.K1K2, k1=-0.21, k2=1e-12))
    text = export(calibration, format_name, ExportOptions())
    text = text.replace("%YAML:1.0", "").replace("!!opencv-matrix", "")  # OpenCV's own header and tag

    def strings(value):
        if isinstance(value, dict):
            return [s for v in value.values() for s in strings(v)]
        if isinstance(value, list):
            return [s for v in value for s in strings(v)]
        return [value] if isinstance(value, str) and value.strip().lstrip("+-").replace(".", "", 1).replace(
            "e", "", 1).replace("-", "").replace("+", "").isdigit() else []

    assert strings(yaml.safe_load(text)) == [], text
