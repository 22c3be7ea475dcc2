"""``selfcal extract --bag``: small ROS 1 and ROS 2 bags of rendered images and tf, written with rosbags itself;
the poses looked up at the images' stamps match the truth, and the ROS 2 bag calibrates within three standard
errors of it."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from helpers import run_cli
from selfcal.camera import Intrinsics
from selfcal.errors import InputError
from selfcal.geometry import invert_transform, make_transform
from selfcal.io.session_file import load_session
from selfcal.io.tf_buffer import TfBuffer

cv2 = pytest.importorskip("cv2", reason="OpenCV is not installed (pip install 'selfcal[vision]')")
pytest.importorskip("rosbags", reason="rosbags is not installed (pip install 'selfcal[ros]')")

from rosbags.typesys import Stores, get_types_from_msg, get_typestore  # noqa: E402

from selfcal.sim.render import render_world  # noqa: E402
from selfcal.sim.scenes import rich_world  # noqa: E402
from selfcal.vision.rosbag import decode_image  # noqa: E402

START_NS = 1_700_000_000 * 10**9
HOLD_S, MOVE_S, TF_HZ, IMAGE_HZ = 1.0, 1.0, 50, 2
#: T_base_link_mount: a static link between the base and the moving one, published on /tf_static.
T_STATIC = make_transform(Rotation.from_euler("z", 30, degrees=True).as_matrix(), [0.1, -0.2, 0.05])


def timeline(T_base_flange_m: np.ndarray):
    """(stamp_ns, T_base_flange) at TF_HZ: a hold at every station, a straight move to the next."""
    samples, t = [], 0.0
    for i, T in enumerate(T_base_flange_m):
        for _ in range(int(HOLD_S * TF_HZ)):
            samples.append((t, T))
            t += 1 / TF_HZ
        if i + 1 < len(T_base_flange_m):
            nxt = T_base_flange_m[i + 1]
            slerp = Slerp([0, 1], Rotation.from_matrix([T[:3, :3], nxt[:3, :3]]))
            for k in range(int(MOVE_S * TF_HZ)):
                share = k / (MOVE_S * TF_HZ)
                samples.append((t, make_transform(slerp([share]).as_matrix()[0],
                                                  (1 - share) * T[:3, 3] + share * nxt[:3, 3])))
                t += 1 / TF_HZ
    return [(START_NS + int(round(s * 1e9)), T) for s, T in samples]


def station_at(seconds: float, count: int) -> int:
    return min(int(seconds // (HOLD_S + MOVE_S)), count - 1)


def write_bag(path, kind: str, world, images: list[np.ndarray], empty: tuple[int, ...] = ()):
    """A bag with /tf (base_link -> mount static, mount -> tool0 moving), /tf_static and /camera/image; the
    image messages numbered in ``empty`` hold no pixels."""
    store = get_typestore(Stores.ROS1_NOETIC if kind == "ros1" else Stores.ROS2_HUMBLE)
    if "tf2_msgs/msg/TFMessage" not in store.types:  # ROS 1's store lacks it: its definition, as tf2_msgs has it
        store.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))
    types = store.types
    ros1 = kind == "ros1"

    def header(stamp_ns, frame):
        time = types["builtin_interfaces/msg/Time"](sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9)
        return types["std_msgs/msg/Header"](seq=0, stamp=time, frame_id=frame) if ros1 else \
            types["std_msgs/msg/Header"](stamp=time, frame_id=frame)

    def transform(stamp_ns, parent, child, T):
        q = Rotation.from_matrix(T[:3, :3]).as_quat()
        return types["geometry_msgs/msg/TransformStamped"](
            header=header(stamp_ns, parent), child_frame_id=child,
            transform=types["geometry_msgs/msg/Transform"](
                translation=types["geometry_msgs/msg/Vector3"](x=T[0, 3], y=T[1, 3], z=T[2, 3]),
                rotation=types["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3])))

    poses_m = world.T_base_flange.copy()
    poses_m[:, :3, 3] /= 1000.0
    samples = timeline(poses_m)
    if ros1:
        from rosbags.rosbag1 import Writer
        writer = Writer(path)
    else:
        from rosbags.rosbag2 import StoragePlugin, Writer
        writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP if kind == "mcap" else StoragePlugin.SQLITE3)
    serialize = store.serialize_ros1 if ros1 else store.serialize_cdr
    compressed = kind != "sqlite3"
    image_type = "sensor_msgs/msg/CompressedImage" if compressed else "sensor_msgs/msg/Image"
    with writer:
        tf = writer.add_connection("/tf", "tf2_msgs/msg/TFMessage", typestore=store)
        tf_static = writer.add_connection("/tf_static", "tf2_msgs/msg/TFMessage", typestore=store)
        camera = writer.add_connection("/camera/image", image_type, typestore=store)
        message = types["tf2_msgs/msg/TFMessage"](transforms=[transform(START_NS, "base_link", "mount", T_STATIC)])
        writer.write(tf_static, START_NS, serialize(message, "tf2_msgs/msg/TFMessage"))
        for stamp, T in samples:
            moving = transform(stamp, "mount", "tool0", invert_transform(T_STATIC) @ T)
            writer.write(tf, stamp, serialize(types["tf2_msgs/msg/TFMessage"](transforms=[moving]),
                                              "tf2_msgs/msg/TFMessage"))
        duration = (samples[-1][0] - START_NS) / 1e9
        for k in range(int(duration * IMAGE_HZ)):
            stamp = START_NS + int(round((k + 0.25) / IMAGE_HZ * 1e9))
            image = images[station_at((stamp - START_NS) / 1e9, len(images))]
            if k in empty:
                image = image[:0, :0]
            if compressed:
                data = np.frombuffer(cv2.imencode(".jpg" if kind == "mcap" else ".png", image)[1], np.uint8)
                message = types[image_type](header=header(stamp, "camera"), format="jpeg" if kind == "mcap" else "png",
                                            data=data)
            else:
                message = types[image_type](header=header(stamp, "camera"), height=image.shape[0],
                                            width=image.shape[1], encoding="mono8", is_bigendian=0,
                                            step=image.shape[1], data=image.reshape(-1))
            writer.write(camera, stamp, serialize(message, image_type))
    return path


@pytest.fixture(scope="module")
def world_and_images(tmp_path_factory):
    world = rich_world()
    folder = tmp_path_factory.mktemp("render")
    paths = render_world(world, folder, feature="rings", rng=np.random.default_rng(3))
    return world, [cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) for p in paths]


@pytest.mark.parametrize("kind", ["mcap", "sqlite3", "ros1"])
def test_a_bag_gives_one_station_per_stop_with_the_recorded_poses(world_and_images, tmp_path, kind):
    world, images = world_and_images
    bag = write_bag(tmp_path / ("cell.bag" if kind == "ros1" else "cell"), kind, world, images)
    out = tmp_path / "cell.yaml"
    code, stdout, err = run_cli("extract", "--bag", bag, "--image-topic", "/camera/image", "--base-frame", "base_link",
                                "--flange-frame", "tool0", "--stationary", "--detector", "circles", "--out", out)
    assert code == 0, err
    assert "the flange moved faster than 5 mm/s" in stdout and "11 stop(s) of the robot" in stdout
    session = load_session(out)
    assert len(session.stations) == 11 and session.length_unit == "m"
    truth = world.T_base_flange.copy()
    truth[:, :3, 3] /= 1000.0
    order = sorted(range(11), key=lambda s: session.names[s])  # img names follow the bag's order
    np.testing.assert_allclose(session.T_base_flange[order], truth, atol=1e-7)
    assert all((out.parent / station.image).is_file() for station in session.stations)
    if kind != "mcap":
        return
    code, stdout, err = run_cli("solve", out, "--json", "--pixel-noise", "0.1")
    assert code == 0, err
    result = json.loads(stdout)
    std = result["std_errors"]
    for name in ("fu", "fv", "u0", "v0"):
        assert abs(result["intrinsics"][name] - Intrinsics.from_K(world.K).as_dict()[name]) < 3 * std[name], name
    T, T_true = np.array(result["T_flange_camera"]), world.T_flange_camera
    for axis, error in zip("xyz", T[:3, 3] * 1000 - T_true[:3, 3]):
        assert abs(error) < 3 * std[f"translation_{axis}"] * 1000, axis


def test_a_failed_bag_extraction_leaves_the_previous_images_and_session_whole(world_and_images, tmp_path):
    world, images = world_and_images
    bag = write_bag(tmp_path / "cell", "mcap", world, images)
    out = tmp_path / "cell.yaml"
    arguments = ["extract", "--bag", bag, "--image-topic", "/camera/image", "--base-frame", "base_link",
                 "--flange-frame", "tool0", "--stationary", "--out", out]
    assert run_cli(*arguments, "--detector", "circles")[0] == 0
    before = {p.name: p.read_bytes() for p in (tmp_path / "cell-images").iterdir()}
    session_before = out.read_text()
    code, _, err = run_cli(*arguments, "--detector", "chessboard:9x6")  # no chessboard in these images
    assert code == 2 and "board was not found" in err, err
    assert {p.name: p.read_bytes() for p in (tmp_path / "cell-images").iterdir()} == before
    assert out.read_text() == session_before
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []  # no staging folder left
    assert run_cli(*arguments, "--detector", "circles")[0] == 0  # a good run replaces them, in place
    session = load_session(out)
    assert all((out.parent / station.image).is_file() and station.image.startswith("cell-images/")
               for station in session.stations)


def test_an_empty_image_message_is_left_out_and_named(world_and_images, tmp_path):
    world, images = world_and_images
    bag = write_bag(tmp_path / "cell", "sqlite3", world, images, empty=(2, 21))  # a move, a hold
    code, stdout, err = run_cli("extract", "--bag", bag, "--image-topic", "/camera/image", "--base-frame", "base_link",
                                "--flange-frame", "tool0", "--stationary", "--detector", "circles",
                                "--out", tmp_path / "cell.yaml")
    assert code == 0, err
    assert "2 image(s) on /camera/image left out, unreadable" in stdout and "0 x 0 mono8 pixels" in stdout
    assert len(load_session(tmp_path / "cell.yaml").stations) == 11


@pytest.mark.parametrize("message, msgtype", [
    ({"format": "jpeg", "data": np.zeros(0, np.uint8)}, "sensor_msgs/msg/CompressedImage"),
    ({"format": "png", "data": np.zeros(9, np.uint8)}, "sensor_msgs/msg/CompressedImage"),
    ({"height": 4, "width": 5, "encoding": "mono8", "is_bigendian": 0, "step": 5, "data": np.zeros(19, np.uint8)},
     "sensor_msgs/msg/Image"),
    ({"height": 4, "width": 5, "encoding": "rgb8", "is_bigendian": 0, "step": 5, "data": np.zeros(20, np.uint8)},
     "sensor_msgs/msg/Image")])
def test_a_damaged_image_message_is_an_input_error(message, msgtype):
    with pytest.raises(InputError, match="could not be decoded|empty or cut short"):
        decode_image(type("Message", (), message)(), msgtype)


def test_bag_errors_name_the_topic_and_the_frames(world_and_images, tmp_path):
    world, images = world_and_images
    bag = write_bag(tmp_path / "cell", "mcap", world, images[:2] * 6)
    base = ["extract", "--bag", bag, "--detector", "circles", "--out", tmp_path / "x.yaml"]
    code, _, err = run_cli(*base, "--image-topic", "/camera/rgb", "--base-frame", "base_link", "--flange-frame", "tool0")
    assert code == 2 and "has no image topic of that name; its image topics are /camera/image" in err
    code, _, err = run_cli(*base, "--image-topic", "/camera/image", "--base-frame", "world", "--flange-frame", "tool0")
    assert code == 2 and "no path from 'tool0' up to 'world'; its frames are base_link, mount, tool0" in err
    code, _, err = run_cli(*base, "--image-topic", "/camera/image", "--base-frame", "base_link")
    assert code == 2 and "--bag needs --flange-frame" in err
    code, _, err = run_cli(*base, "--image-topic", "/camera/image", "--base-frame", "base_link", "--flange-frame",
                           "tool0", "--poses", "p.csv")
    assert code == 2 and "a bag brings its own images and poses" in err
    code, _, err = run_cli(*base, "--image-topic", "/camera/image", "--base-frame", "base_link", "--flange-frame",
                           "tool0", "--tf-tolerance", "1e308")  # the fuzzing's find: in nanoseconds, an overflow
    assert code == 2 and "--tf-tolerance" in err and "must be at most 86400" in err and len(err.splitlines()) == 1


def test_the_tf_buffer_interpolates_and_refuses_gaps():
    buffer = TfBuffer(tolerance_s=0.05)
    buffer.add("base", "flange", 0, make_transform(np.eye(3), [0, 0, 0]), static=False)
    buffer.add("base", "flange", 10**8, make_transform(Rotation.from_euler("z", 10, degrees=True).as_matrix(),
                                                       [1.0, 0, 0]), static=False)
    buffer.add("base", "flange", 10**9, make_transform(np.eye(3), [1.0, 0, 0]), static=False)
    half = buffer.lookup("base", "flange", 5 * 10**7)
    np.testing.assert_allclose(half[:3, 3], [0.5, 0, 0])
    assert np.isclose(Rotation.from_matrix(half[:3, :3]).magnitude(), np.radians(5))
    assert buffer.lookup("base", "flange", 5 * 10**8) is None  # 0.4 s from the nearest record
    assert buffer.lookup("base", "flange", -1) is None and buffer.lookup("base", "flange", 2 * 10**9) is None
    linear, angular = buffer.speed("base", "flange", 5 * 10**7, half_window_s=0.04)
    assert np.isclose(linear, 10.0) and np.isclose(angular, 100.0)


@pytest.mark.parametrize("edges, loop", [([("mount", "mount"), ("mount", "tool0")], "mount -> mount"),
                                         ([("a", "b"), ("b", "a"), ("b", "tool0")], "b -> a -> b")])
def test_a_tf_loop_is_named_not_followed_forever(edges, loop):
    """The fuzzing found a frame that is its own parent: the walk up the tree never ended (a hang)."""
    buffer = TfBuffer()
    for parent, child in edges:
        buffer.add(parent, child, 0, np.eye(4), static=True)
    with pytest.raises(InputError, match=f"run in a loop \\({loop}\\): the recording is no tf tree"):
        buffer.chain("base_link", "tool0")


@pytest.mark.parametrize("encoding, channels, dtype", [("mono8", 1, np.uint8), ("bgr8", 3, np.uint8),
                                                       ("rgb8", 3, np.uint8), ("rgba8", 4, np.uint8),
                                                       ("mono16", 1, np.uint16)])
def test_raw_images_decode_to_the_same_gray(encoding, channels, dtype):
    gray = np.random.default_rng(1).integers(0, 256, (6, 5)).astype(np.uint8)
    if dtype == np.uint16:
        pixels = gray.astype(np.uint16) * 257
    elif channels == 1:
        pixels = gray
    else:
        pixels = np.repeat(gray[:, :, None], channels, axis=2)
    raw = np.ascontiguousarray(pixels).view(np.uint8).reshape(6, -1)
    padded = np.hstack([raw, np.zeros((6, 3), np.uint8)])  # a row step longer than the row
    message = type("Image", (), {"height": 6, "width": 5, "encoding": encoding, "is_bigendian": 0,
                                 "step": padded.shape[1], "data": padded.reshape(-1)})()
    np.testing.assert_array_equal(decode_image(message, "sensor_msgs/msg/Image"), gray)


@pytest.mark.parametrize("translation, quaternion, rigid", [
    ((0.1, 0.2, 0.3), (0.0, 0.0, 0.0, 1.0), True),
    ((0.1, 0.2, 1e308), (0.0, 0.0, 0.0, 1.0), False),
    ((0.1, float("nan"), 0.3), (0.0, 0.0, 0.0, 1.0), False),
    ((0.1, 0.2, 0.3), (float("inf"), 0.0, 0.0, 1.0), False),
    ((0.1, 0.2, 0.3), (0.0, 0.0, 0.0, 0.0), False),
    ((0.1, 0.2, 0.3), (0.0, 0.0, 0.7071, 0.7071), True)])
def test_a_tf_transform_that_is_no_rigid_transform_is_left_out(translation, quaternion, rigid):
    """A /tf message with a number that is not finite, beyond any robot, or a quaternion far from unit length
    (the fuzzing found NaN and 1e308 crash the interpolation) is left out and counted, not used."""
    from types import SimpleNamespace

    from selfcal.vision.rosbag import _transform

    message = SimpleNamespace(transform=SimpleNamespace(
        translation=SimpleNamespace(**dict(zip("xyz", translation))),
        rotation=SimpleNamespace(**dict(zip("xyzw", quaternion)))))
    T = _transform(message)
    assert (T is not None) == rigid
    if rigid:
        expected = Rotation.from_quat(quaternion).as_matrix()
        assert np.allclose(T[:3, :3], expected, atol=1e-12) and np.allclose(T[:3, 3], translation)
