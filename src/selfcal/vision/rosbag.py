"""Images and flange poses from a ROS bag (ROS 1 ``.bag``, ROS 2 sqlite3 or MCAP), read with the pure-Python
``rosbags`` library: no ROS installation needed.

Each image of ``image_topic`` (``sensor_msgs/Image`` or ``CompressedImage``) is paired with the flange pose
``T_base_flange`` that /tf and /tf_static give at the image's header stamp (:class:`~selfcal.io.tf_buffer.TfBuffer`:
interpolated; refused when the tf was not recorded within a tolerance of the stamp). An image taken while the
flange moved faster than a threshold is refused too: its pose and its pixels are not of one instant.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from selfcal.errors import InputError
from selfcal.geometry import make_transform, quaternion_to_matrix
from selfcal.io.images import decode, write_image
from selfcal.io.tf_buffer import TfBuffer

IMAGE_TYPES = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage")
TF_TYPE = "tf2_msgs/msg/TFMessage"
#: Default largest flange speed of an image that is kept: metres per second, degrees per second.
MAX_SPEED = (0.005, 0.5)
#: Default largest gap between an image's stamp and the nearest tf record of a moving link, seconds.
TF_TOLERANCE_S = 0.05


@dataclass(frozen=True)
class BagFrames:
    """The images of a bag that have a flange pose.

    Attributes
    ----------
    names : list of str
        ``img0000``, ... by the image's order on its topic.
    images : list of numpy.ndarray
        8-bit grayscale images.
    T_base_flange : numpy.ndarray, shape (S, 4, 4)
        Flange poses in metres (tf's unit).
    notes : list of str
        What was left out and why.
    """

    names: list[str]
    images: list[np.ndarray]
    T_base_flange: np.ndarray
    notes: list[str]


def _stamp_ns(header) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


#: A /tf translation beyond this many metres is no robot's (selfcal.session.MAX_REACH_M refuses such poses too).
TF_REACH_M = 1e5


def _transform(message) -> np.ndarray | None:
    """A geometry_msgs Transform as ``T (4, 4)``; None for one that is no rigid transform (a number that is not
    finite, a translation beyond :data:`TF_REACH_M`, a quaternion far from unit length)."""
    t, q = message.transform.translation, message.transform.rotation
    translation, quaternion = np.array([t.x, t.y, t.z], float), np.array([q.x, q.y, q.z, q.w], float)
    if not (np.all(np.isfinite(translation)) and np.all(np.abs(translation) < TF_REACH_M)
            and np.all(np.isfinite(quaternion)) and abs(np.linalg.norm(quaternion) - 1) < 0.01):
        return None
    return make_transform(quaternion_to_matrix(quaternion), translation)


def decode_image(message, msgtype: str) -> np.ndarray:
    """An 8-bit grayscale image from a ``sensor_msgs`` Image (mono8/16, rgb8, bgr8, rgba8, bgra8) or
    CompressedImage (JPEG, PNG)."""
    if msgtype.endswith("CompressedImage"):
        data = np.asarray(message.data, dtype=np.uint8)
        image, said = decode(data, cv2.IMREAD_GRAYSCALE)
        if image is None:
            raise InputError(f"a CompressedImage in format {message.format!r} of {data.size} bytes could not be decoded"
                             + (f" ({said})" if said else ""))
        return image
    channels = {"mono8": 1, "8UC1": 1, "mono16": 1, "16UC1": 1, "rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4}
    if message.encoding not in channels:
        raise InputError(f"image encoding {message.encoding!r} is not read; use mono8, mono16, rgb8, bgr8, rgba8 or "
                         "bgra8, or a CompressedImage")
    depth = 2 if message.encoding in ("mono16", "16UC1") else 1
    data = np.asarray(message.data, dtype=np.uint8)
    row_bytes = message.width * channels[message.encoding] * depth
    if message.height < 1 or message.width < 1 or message.step < row_bytes or data.size < message.height * message.step:
        raise InputError(f"an Image of {message.width} x {message.height} {message.encoding} pixels, step "
                         f"{message.step}, holds {data.size} bytes: it is empty or cut short")
    rows = data[:message.height * message.step].reshape(message.height, message.step)
    pixels = rows[:, :row_bytes]
    if depth == 2:
        pixels = pixels.view(">u2" if message.is_bigendian else "<u2")
        return (pixels.astype(np.float64) / 257.0).round().astype(np.uint8).reshape(message.height, message.width)
    image = pixels.reshape(message.height, message.width, channels[message.encoding])
    conversion = {"rgb8": cv2.COLOR_RGB2GRAY, "bgr8": cv2.COLOR_BGR2GRAY, "rgba8": cv2.COLOR_RGBA2GRAY,
                  "bgra8": cv2.COLOR_BGRA2GRAY}.get(message.encoding)
    return image[:, :, 0].copy() if conversion is None else cv2.cvtColor(image, conversion)


def read_bag(path: str | Path, image_topic: str, base_frame: str, flange_frame: str, *, every: int = 1,
             stationary: bool = False, tf_tolerance_s: float = TF_TOLERANCE_S,
             max_speed: tuple[float, float] = MAX_SPEED) -> BagFrames:
    """The images of ``image_topic`` with their flange poses (see the module docstring).

    Parameters
    ----------
    every : int
        Keep every ``every``-th usable image.
    stationary : bool
        Keep one image per stop of the robot (the middle one of each run of usable images) instead.
    max_speed : (float, float)
        Largest flange speed, metres and degrees per second, of an image that is kept.

    Raises
    ------
    InputError
        An unreadable bag, an image topic or frame it does not have, or no usable image.
    """
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    path = Path(path)
    if not path.exists():
        raise InputError(f"--bag {path}: no such file or folder")
    buffer = TfBuffer(tf_tolerance_s)
    images: list[tuple[int, np.ndarray]] = []
    unreadable: list[str] = []
    broken = 0
    try:
        with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
            topics = {c.topic: c.msgtype for c in reader.connections}
            if image_topic not in topics or topics[image_topic] not in IMAGE_TYPES:
                image_topics = [t for t, m in topics.items() if m in IMAGE_TYPES]
                raise InputError(f"--image-topic {image_topic}: {path} has no image topic of that name; its image "
                                 f"topics are {', '.join(image_topics) or 'none'}")
            wanted = [c for c in reader.connections
                      if c.topic == image_topic or (c.topic in ("/tf", "/tf_static") and c.msgtype == TF_TYPE)]
            for connection, _, raw in reader.messages(connections=wanted):
                message = reader.deserialize(raw, connection.msgtype)
                if connection.topic == image_topic:
                    try:
                        images.append((_stamp_ns(message.header), decode_image(message, connection.msgtype)))
                    except InputError as error:  # one damaged message does not spoil the bag
                        unreadable.append(f"{_stamp_ns(message.header) / 1e9:.3f} s: {error}")
                    continue
                for transform in message.transforms:
                    T = _transform(transform)
                    if T is None:
                        broken += 1
                        continue
                    buffer.add(transform.header.frame_id, transform.child_frame_id, _stamp_ns(transform.header), T,
                               static=connection.topic == "/tf_static")
    except InputError:
        raise
    except Exception as error:  # noqa: BLE001 - rosbags raises its own error types for damaged bags
        raise InputError(f"--bag {path}: cannot read the bag ({type(error).__name__}: {error})") from None
    buffer.chain(base_frame, flange_frame)  # a missing frame is an error before anything else
    notes = [f"{len(unreadable)} image(s) on {image_topic} left out, unreadable (the first at {unreadable[0]})"] \
        if unreadable else []
    if broken:
        notes.append(f"{broken} transform(s) on /tf or /tf_static left out: not a rigid transform (a number that is not "
                     f"finite or beyond {TF_REACH_M:g} m, or a quaternion far from unit length)")
    return _select(images, buffer, base_frame, flange_frame, every, stationary, max_speed, notes)


def _select(images, buffer: TfBuffer, base_frame: str, flange_frame: str, every: int, stationary: bool,
            max_speed: tuple[float, float], notes: list[str]) -> BagFrames:
    usable, no_tf, moving = [], 0, 0
    for index, (stamp, image) in enumerate(images):
        T = buffer.lookup(base_frame, flange_frame, stamp)
        speed = buffer.speed(base_frame, flange_frame, stamp)
        if T is None or speed is None:
            no_tf += 1
        elif speed[0] > max_speed[0] or speed[1] > max_speed[1]:
            moving += 1
        else:
            usable.append((index, image, T))
    if no_tf:
        notes.append(f"{no_tf} image(s) left out: no tf {base_frame} -> {flange_frame} within "
                     f"{buffer.tolerance_ns / 1e9:g} s of their stamp")
    if moving:
        notes.append(f"{moving} image(s) left out: the flange moved faster than {max_speed[0] * 1000:g} mm/s or "
                     f"{max_speed[1]:g} deg/s")
    if stationary:
        stops, current = [], []
        for entry in usable:
            if current and entry[0] != current[-1][0] + 1:
                stops.append(current)
                current = []
            current.append(entry)
        if current:
            stops.append(current)
        chosen = [stop[len(stop) // 2] for stop in stops]
        notes.append(f"{len(chosen)} stop(s) of the robot, one image each (of {len(usable)} still images)")
    else:
        chosen = usable[::every]
    if len(chosen) < 2:
        raise InputError(f"only {len(chosen)} of the bag's {len(images)} images have a flange pose and a still robot "
                         f"({'; '.join(notes) or 'no image on the topic'})")
    return BagFrames([f"img{index:04d}" for index, _, _ in chosen], [image for _, image, _ in chosen],
                     np.stack([T for _, _, T in chosen]), notes)


def write_frames(frames: BagFrames, folder: Path) -> list[Path]:
    """The images as PNG files ``folder/<name>.png`` (the session names them; the report overlays them)."""
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, image in zip(frames.names, frames.images):
        path = folder / f"{name}.png"
        write_image(path, image)
        paths.append(path)
    return paths
