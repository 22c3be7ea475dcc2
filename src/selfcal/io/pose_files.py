"""Robot pose files as data sets and controllers write them, and the pairing of images with their poses.

Formats (``selfcal extract --pose-format``), each optionally followed by ``:inverse`` when the file holds
``T_flange_base`` instead of ``T_base_flange``:

* ``rowmajor4x4``, ``colmajor4x4``, ``rowmajor3x4``, ``colmajor3x4``: text matrices (``T_base_flange``, 16 or 12
  numbers in row- or column-major order), one per line or over several lines, white space, commas or brackets
  between the numbers; a line holding one integer (a count or an index) is skipped. E.g. RWHE-Calib's
  ``RobotPosesVec.txt``. No unit in the file: ``--units`` is required;
* ``visp_yaml``: one ViSP pose file per image (``rows: 6, cols: 1, data: [[tx], [ty], [tz], [tux], [tuy],
  [tuz]]``), metres and theta-u (a rotation vector in radians);
* ``csv:CONVENTION``: a CSV file with a header (comma, semicolon or tab separated); the columns named as
  :data:`CSV_COLUMNS` gives for the convention (any order, case-insensitive), and optionally an ``image`` or
  ``station`` column that pairs each row with an image by name. ``--units`` is required; conventions with
  angles need ``--angle-unit``;
* ``yaml:CONVENTION``: key-value YAML or JSON, a mapping with the same names as the CSV columns (or a ROS pose:
  ``position``/``translation`` and ``orientation``/``rotation`` with x, y, z, w, for ``xyz_quat_xyzw``), or a
  list of them (with ``image`` or ``station`` keys to pair by name);
* ``opencv_yaml[:KEY]``: OpenCV FileStorage YAML (``%YAML:1.0``, ``!!opencv-matrix``) holding a 4x4 or 3x4
  matrix; ``KEY`` names it, or ``ROTATION,TRANSLATION`` two of them (a 3x3 matrix or a rotation vector in
  radians, and a translation);
* ``npz[:KEY]``: a NumPy ``.npz`` or ``.npy`` file, one ``(4, 4)`` or ``(3, 4)`` array, or ``(N, 4, 4)`` for N
  poses; ``KEY`` as for ``opencv_yaml``.

``--poses`` is one file, or a glob of one file per image (sorted with digits as numbers). Images pair with
poses by a name column, by file (an image and a pose file of the same stem, or the same number in it), or in
order; :func:`pair_images_with_poses` says which.
"""

from __future__ import annotations

import csv
import io
import re
from dataclasses import dataclass
from glob import glob
from pathlib import Path

import numpy as np

from selfcal.errors import InputError
from selfcal.geometry import (INVERSE_SUFFIX, RotationRepairs, exp_so3, invert_transform, make_transform,
                              parse_pose_convention, pose_to_transform, transform_to_pose)
from selfcal.io.structured import read_structured_file

#: The text matrix layouts: numbers per pose, and how they fill ``T``.
MATRIX_LAYOUTS = {"rowmajor4x4": 16, "colmajor4x4": 16, "rowmajor3x4": 12, "colmajor3x4": 12}
POSE_FORMATS = (*MATRIX_LAYOUTS, "visp_yaml", "csv:<convention>", "yaml:<convention>", "opencv_yaml[:KEY]",
                "npz[:KEY]")
#: Columns or keys that name the image (by file name or stem) or the station (by image stem) of a pose.
NAME_COLUMNS = ("image", "station")
#: Image files a folder given as ``--images`` holds.
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm")

_GENERIC_COLUMNS = {
    "matrix": [f"m{r}{c}" for r in range(4) for c in range(4)],
    "quat_wxyz": ["x", "y", "z", "qw", "qx", "qy", "qz"],
    "quat_xyzw": ["x", "y", "z", "qx", "qy", "qz", "qw"],
    "rotvec": ["x", "y", "z", "rx", "ry", "rz"],
    "euler": ["x", "y", "z", "a1", "a2", "a3"],
}
#: Column names of each pose convention in a CSV file (values are read by name, in this order).
CSV_COLUMNS = {
    "kuka_abc": ["x", "y", "z", "a", "b", "c"],
    "fanuc_wpr": ["x", "y", "z", "w", "p", "r"],
    "abb_quat": ["x", "y", "z", "q1", "q2", "q3", "q4"],
    "ur_rotvec": ["x", "y", "z", "rx", "ry", "rz"],
}


def natural_key(path: str | Path):
    """Sort key that orders ``img2`` before ``img10`` (digit runs compare as numbers)."""
    return [int(part) if part.isdigit() else part.lower() for part in re.split(r"(\d+)", Path(path).name)]


def csv_columns(convention: str) -> list[str]:
    """The CSV column names of a pose convention."""
    parsed = parse_pose_convention(convention)
    return CSV_COLUMNS.get(parsed.name, _GENERIC_COLUMNS[parsed.kind])


def pose_for_file(T: np.ndarray, convention: str, *, degrees: bool) -> list[float]:
    """A transform ``(4, 4)`` in a pose convention, as a file shows it: to 15 significant digits, and 0 below 1e-14,
    so that a value that is 0 or 90 up to rounding (4.3e-17, 89.99999999999999) is written as such; the change is
    far below any robot's resolution and keeps exact data exact to 1e-9."""
    return [0.0 if abs(v) < 1e-14 else float(f"{v:.15g}") for v in transform_to_pose(T, convention, degrees=degrees)]


def pose_csv_text(names: list[str], poses: np.ndarray, convention: str, *, degrees: bool,
                  name_column: str = "station") -> str:
    """Poses ``(S, 4, 4)`` as a CSV with a header (``name_column`` and the convention's columns), as
    :func:`read_pose_csv` reads it."""
    handle = io.StringIO()
    writer = csv.writer(handle, lineterminator="\n")
    writer.writerow([name_column, *csv_columns(convention)])
    for name, T in zip(names, poses):
        writer.writerow([name, *(f"{v:.9g}" for v in pose_for_file(T, convention, degrees=degrees))])
    return handle.getvalue()


def _read_text(path: Path) -> str:
    try:
        return path.read_text(encoding="utf-8", errors="strict")
    except OSError as error:
        raise InputError(f"{path}: cannot read the file ({error.strerror or error})") from None
    except UnicodeDecodeError:
        raise InputError(f"{path}: not a text file (bytes that are not UTF-8)") from None


_NUMBER_SEPARATORS = re.compile(r"[\s,;\[\]()]+")


def _matrix_to_transform(values: list[float], layout: str, repairs: list[float]) -> np.ndarray:
    """One pose of a text matrix layout as ``T (4, 4)``."""
    array = np.array(values, dtype=float)
    if layout == "rowmajor4x4":
        matrix = array.reshape(4, 4)
    elif layout == "colmajor4x4":
        matrix = array.reshape(4, 4).T
    else:
        matrix = np.vstack([array.reshape(3, 4) if layout == "rowmajor3x4" else array.reshape(4, 3).T,
                            [0.0, 0.0, 0.0, 1.0]])
    return pose_to_transform(matrix.ravel().tolist(), "matrix", degrees=True, repairs=repairs)


def read_matrices(path: str | Path, layout: str = "rowmajor4x4") -> np.ndarray:
    """Poses written as text matrices (:data:`MATRIX_LAYOUTS`): one per line or over several lines, any separator;
    lines of one integer (a count or an index) and ``#`` comments are skipped. Returns ``T (S, 4, 4)`` in the
    file's length unit."""
    path = Path(path)
    size = MATRIX_LAYOUTS[layout]
    poses, current, start, repairs = [], [], 0, RotationRepairs()
    for number, line in enumerate(_read_text(path).splitlines(), start=1):
        text = line.split("#", 1)[0].strip()
        fields = [f for f in _NUMBER_SEPARATORS.split(text) if f]
        if not fields or (len(fields) == 1 and re.fullmatch(r"[+-]?\d+", fields[0])):
            continue
        try:
            values = [float(f) for f in fields]
        except ValueError:
            raise InputError(f"{path}: line {number}: expected numbers, got {text[:60]!r}") from None
        if not current:
            start = number
        current.extend(values)
        if len(current) > size:
            raise InputError(f"{path}: line {number}: a {layout} pose is {size} numbers, but the lines from {start} "
                             f"hold {len(current)}; check --pose-format (rowmajor4x4, colmajor4x4, rowmajor3x4, "
                             "colmajor3x4)")
        if len(current) == size:
            try:
                poses.append(_matrix_to_transform(current, layout, repairs))
            except InputError as error:
                raise InputError(f"{path}: line {start}: {error}; check --pose-format (row- or column-major)") \
                    from None
            current = []
    if current:
        raise InputError(f"{path}: line {start}: the last pose has {len(current)} of the {size} numbers of a "
                         f"{layout} pose")
    if not poses:
        raise InputError(f"{path}: no poses")
    repairs.warn(path)
    return np.array(poses)


def read_rowmajor4x4(path: str | Path) -> np.ndarray:
    """One row-major 4x4 ``T_base_flange`` per line (16 numbers, any white space), e.g. RWHE-Calib's
    ``RobotPosesVec.txt``. Returns ``(S, 4, 4)`` in the file's length unit."""
    return read_matrices(path, "rowmajor4x4")


def read_visp_pose(path: str | Path) -> np.ndarray:
    """A ViSP pose file: translation in metres, then theta-u in radians. Returns ``T (4, 4)`` in metres."""
    data = read_structured_file(path)
    not_visp = InputError(f"{path}: not a ViSP pose (rows: 6, cols: 1, data: six rows of one number)")
    try:
        values = [float(np.ravel(row)[0]) for row in data["data"]]
    except (TypeError, KeyError, ValueError, IndexError):
        raise not_visp from None
    if data.get("rows") != 6 or len(values) != 6:
        raise not_visp
    try:
        return pose_to_transform(values, "xyz_rotvec", degrees=False)
    except InputError as error:
        raise InputError(f"{path}: {error}") from None


def _csv_rows(path: Path) -> list[list[str]]:
    """The rows of a CSV file separated by commas, semicolons or tabs (whichever its header uses)."""
    text = _read_text(path)
    first = next((line for line in text.splitlines() if line.strip()), "")
    delimiter = max(",;\t", key=first.count)
    if first.count(delimiter) == 0:
        return [line.split() for line in text.splitlines()]
    return list(csv.reader(io.StringIO(text, newline=""), delimiter=delimiter))


def read_pose_csv(path: str | Path, convention: str, *, degrees: bool) -> tuple[np.ndarray, list[str] | None]:
    """Read a CSV pose file; returns the poses ``(S, 4, 4)`` and the names of the ``image`` or ``station`` column
    (or None)."""
    poses, names, _ = read_pose_table(path, convention, degrees=degrees)
    return poses, names


def read_pose_table(path: str | Path, convention: str, *, degrees: bool) \
        -> tuple[np.ndarray, list[str] | None, str | None]:
    """:func:`read_pose_csv`, and which name column the names come from (``image``, ``station`` or None)."""
    path = Path(path)
    columns = csv_columns(convention)
    rows = _csv_rows(path)
    if not rows:
        raise InputError(f"{path}: empty file")
    header = [h.strip().lower() for h in rows[0]]
    missing = [c for c in columns if c not in header]
    if missing:
        raise InputError(f"{path}: the header {','.join(rows[0])!r} lacks column(s) {', '.join(missing)}; "
                         f"a {convention} pose has the columns {','.join(columns)} (and optionally image or station)")
    index = [header.index(c) for c in columns]
    name_column = next((c for c in NAME_COLUMNS if c in header), None)
    name_at = header.index(name_column) if name_column is not None else None
    poses, names, repairs = [], [], RotationRepairs()
    for number, row in enumerate(rows[1:], start=2):
        if not any(cell.strip() for cell in row):
            continue
        try:
            values = [float(row[i]) for i in index]
            poses.append(pose_to_transform(values, convention, degrees=degrees, repairs=repairs))
        except (ValueError, IndexError):
            raise InputError(f"{path}: line {number}: expected numbers in columns {', '.join(columns)}") from None
        except InputError as error:
            raise InputError(f"{path}: line {number}: {error}") from None
        if name_at is not None:
            names.append(row[name_at].strip() if name_at < len(row) else "")
    if not poses:
        raise InputError(f"{path}: no poses")
    repairs.warn(path)
    return np.array(poses), (names if name_column is not None else None), name_column


def _ros_pose(entry: dict) -> dict | None:
    """The flat x, y, z, qx, qy, qz, qw of a ROS pose or transform mapping, or None when it is not one."""
    lower = {str(k).lower(): v for k, v in entry.items()}
    position = lower.get("position", lower.get("translation"))
    orientation = lower.get("orientation", lower.get("rotation"))
    if not (isinstance(position, dict) and isinstance(orientation, dict)):
        return None
    flat = {k: v for k, v in position.items()}
    flat.update({f"q{k}": v for k, v in orientation.items()})
    return flat


def read_pose_yaml(path: str | Path, convention: str, *, degrees: bool) \
        -> tuple[np.ndarray, list[str] | None, str | None]:
    """Key-value YAML or JSON poses: a mapping with the convention's :func:`csv_columns` as keys (or a ROS pose for
    ``xyz_quat_xyzw``), or a list of them; returns the poses ``(S, 4, 4)``, the names and their key."""
    path = Path(path)
    data = read_structured_file(path)
    entries = data if isinstance(data, list) else [data]
    columns = csv_columns(convention)
    poses, names, repairs = [], [], RotationRepairs()
    name_key = None
    ros = parse_pose_convention(convention).kind == "quat_xyzw"
    for number, entry in enumerate(entries, start=1):
        where = f"{path}: pose {number}" if isinstance(data, list) else f"{path}"
        if not isinstance(entry, dict):
            raise InputError(f"{where}: expected a mapping of {', '.join(columns)}")
        flat = {str(k).lower(): v for k, v in entry.items()}
        if ros:
            flat.update(_ros_pose(entry) or {})
        missing = [c for c in columns if c not in flat]
        if missing:
            raise InputError(f"{where}: no key(s) {', '.join(missing)}; a {convention} pose has the keys "
                             f"{', '.join(columns)} (and optionally image or station)")
        try:
            poses.append(pose_to_transform([flat[c] for c in columns], convention, degrees=degrees, repairs=repairs))
        except InputError as error:
            raise InputError(f"{where}: {error}") from None
        key = next((c for c in NAME_COLUMNS if c in flat), None)
        if key is not None:
            name_key = key
            names.append(str(flat[key]))
    if not poses:
        raise InputError(f"{path}: no poses")
    if name_key is not None and len(names) != len(poses):
        raise InputError(f"{path}: some poses have an image or station key and some not; give it to every pose")
    repairs.warn(path)
    return np.array(poses), (names if name_key else None), name_key


def _opencv_storage(path: Path) -> dict[str, np.ndarray]:
    """The matrices of an OpenCV FileStorage YAML file, by name."""
    import yaml  # only here: the exports and plan import this module for its CSV writer

    text = _read_text(path)
    text = re.sub(r"^%YAML[: ]1\.\d+\s*$", "", text, count=1, flags=re.MULTILINE)
    text = re.sub(r"!!opencv-(?:nd-)?matrix", "", text)
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        raise InputError(f"{path}: not valid YAML{f' (line {mark.line + 1})' if mark else ''}") from None
    if not isinstance(data, dict):
        raise InputError(f"{path}: not an OpenCV FileStorage file (no named matrices)")
    arrays = {}
    for key, value in data.items():
        if isinstance(value, dict) and {"rows", "cols", "data"} <= set(value):
            try:
                arrays[str(key)] = np.array(value["data"], dtype=float).reshape(int(value["rows"]), int(value["cols"]))
            except (TypeError, ValueError):
                raise InputError(f"{path}: matrix {key!r}: its data are not rows x cols numbers") from None
    return arrays


def _npz_arrays(path: Path) -> dict[str, np.ndarray]:
    """The arrays of a ``.npz`` (by name) or ``.npy`` file (named ``array``); no pickled objects."""
    try:
        loaded = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError) as error:
        raise InputError(f"{path}: not a NumPy .npz or .npy file ({error})") from None
    if isinstance(loaded, np.ndarray):
        return {"array": loaded}
    with loaded:
        return {name: loaded[name] for name in loaded.files}


def _poses_of_arrays(arrays: dict[str, np.ndarray], key: str | None, path: Path, repairs: list[float]) -> np.ndarray:
    """``T (N, 4, 4)`` from named arrays: the one named ``key`` (``ROTATION,TRANSLATION`` for two), else the only
    array shaped as poses, else the only 3x3 rotation with the only translation."""
    def shaped_as_poses(a):
        return a.ndim in (2, 3) and a.shape[-2:] in ((4, 4), (3, 4))

    if key is not None and "," in key:
        names = [k.strip() for k in key.split(",")]
        absent = [k for k in names if k not in arrays]
        if len(names) != 2 or absent:
            raise InputError(f"{path}: no array {absent[0] if absent else key!r}; it has {', '.join(arrays) or 'none'}")
        rotation, translation = (np.asarray(arrays[k], dtype=float) for k in names)
        if rotation.size == 3:
            rotation = exp_so3(rotation.ravel())
        if rotation.shape != (3, 3) or translation.size != 3:
            raise InputError(f"{path}: {names[0]} must be a 3x3 rotation or a rotation vector and {names[1]} a "
                             "translation of 3 numbers")
        stack = make_transform(rotation, translation.ravel())[None]
    elif key is not None:
        if key not in arrays:
            raise InputError(f"{path}: no array {key!r}; it has {', '.join(arrays) or 'none'}")
        stack = np.asarray(arrays[key], dtype=float)
        if not shaped_as_poses(stack):
            raise InputError(f"{path}: {key!r} is {'x'.join(map(str, stack.shape))}, not a 4x4 or 3x4 pose")
    else:
        poses = [k for k, a in arrays.items() if shaped_as_poses(a)]
        rotations = [k for k, a in arrays.items() if a.shape == (3, 3)]
        translations = [k for k, a in arrays.items() if a.size == 3]
        if len(poses) == 1:
            stack = np.asarray(arrays[poses[0]], dtype=float)
        elif not poses and len(rotations) == 1 and len(translations) == 1:
            return _poses_of_arrays(arrays, f"{rotations[0]},{translations[0]}", path, repairs)
        else:
            raise InputError(f"{path}: cannot tell which array is the pose (it has {', '.join(arrays) or 'none'}); "
                             "name it in the format, e.g. --pose-format npz:KEY or opencv_yaml:R,t")
    if stack.ndim == 2:
        stack = stack[None]
    if stack.shape[-2] == 3:
        stack = np.concatenate([stack, np.broadcast_to([[[0.0, 0.0, 0.0, 1.0]]], (len(stack), 1, 4))], axis=1)
    out = []
    for i, T in enumerate(stack):
        try:
            out.append(pose_to_transform(T.ravel().tolist(), "matrix", degrees=True, repairs=repairs))
        except InputError as error:
            raise InputError(f"{path}: pose {i + 1}: {error}") from None
    return np.array(out)


@dataclass(frozen=True)
class PoseFile:
    """What a pose source holds.

    Attributes
    ----------
    poses : numpy.ndarray, shape (S, 4, 4)
        ``T_base_flange``, in the file's length unit.
    names : list of str or None
        Names to pair the poses with images by (a name column, or the pose files' stems).
    pairing : str or None
        Where the names come from: ``"image"``, ``"station"`` (a column or key), ``"file"`` (one file per pose).
    length_unit : str or None
        The unit the format defines (``m`` for ViSP), None when the file does not say.
    """

    poses: np.ndarray
    names: list[str] | None
    pairing: str | None
    length_unit: str | None


def _read_one(path: Path, kind: str, argument: str | None, angle_unit: str | None) \
        -> tuple[np.ndarray, list[str] | None, str | None]:
    """The poses of one file of a format, the names it gives and their column."""
    degrees = angle_unit != "rad"
    if kind in MATRIX_LAYOUTS:
        return read_matrices(path, kind), None, None
    if kind == "visp_yaml":
        return read_visp_pose(path)[None], None, None
    if kind == "csv":
        return read_pose_table(path, argument, degrees=degrees)
    if kind == "yaml":
        return read_pose_yaml(path, argument, degrees=degrees)
    repairs = RotationRepairs()
    arrays = _opencv_storage(path) if kind == "opencv_yaml" else _npz_arrays(path)
    poses = _poses_of_arrays(arrays, argument, path, repairs)
    repairs.warn(path)
    return poses, None, None


def _parse_format(pose_format: str, angle_unit: str | None) -> tuple[str, str | None, bool]:
    """``(kind, argument, inverse)`` of a ``--pose-format``."""
    inverse = pose_format.endswith(INVERSE_SUFFIX)
    base = pose_format.removesuffix(INVERSE_SUFFIX)
    kind, _, argument = base.partition(":")
    known = ", ".join(POSE_FORMATS)
    if kind in (*MATRIX_LAYOUTS, "visp_yaml") and not argument:
        return kind, None, inverse
    if kind in ("csv", "yaml"):
        if not argument:
            raise InputError(f"--pose-format {pose_format}: say the convention, e.g. {kind}:xyz_quat_wxyz or "
                             f"{kind}:kuka_abc")
        parsed = parse_pose_convention(argument)
        if parsed.inverse:
            inverse, argument = not inverse, argument[:-len(INVERSE_SUFFIX)]
        if parsed.uses_angle_unit and angle_unit is None:
            raise InputError(f"--pose-format {pose_format}: the poses carry angles; say their unit with "
                             "--angle-unit deg or --angle-unit rad")
        return kind, argument, inverse
    if kind in ("opencv_yaml", "npz"):
        return kind, argument or None, inverse
    raise InputError(f"unknown pose format {pose_format!r}; use one of {known} (each optionally followed by "
                     f"{INVERSE_SUFFIX} for poses written as T_flange_base)")


def _is_glob(source: str) -> bool:
    return any(ch in source for ch in "*?[")


def read_pose_source(source: str, pose_format: str, *, angle_unit: str | None = None) -> PoseFile:
    """Read robot poses in any supported format (see the module's documentation).

    Parameters
    ----------
    source : str
        A file, or a glob pattern of one file per pose (sorted naturally).
    pose_format : str
        One of :data:`POSE_FORMATS`, optionally followed by ``:inverse``.
    angle_unit : str, optional
        ``deg`` or ``rad`` for conventions with angles.
    """
    kind, argument, inverse = _parse_format(pose_format, angle_unit)
    if _is_glob(source):
        files = sorted((Path(f) for f in glob(source)), key=natural_key)
        if not files:
            raise InputError(f"--poses {source!r}: no file matches")
        poses = _one_pose_each(files, kind, argument, angle_unit, f"each file matching {source!r} is one pose")
        names, pairing = [f.stem for f in files], "file"
    else:
        poses, names, pairing = _read_one(Path(source), kind, argument, angle_unit)
    if inverse:
        poses = invert_transform(poses)
    return PoseFile(poses, names, pairing, _length_unit(kind))


def _one_pose_each(files: list[Path], kind: str, argument: str | None, angle_unit: str | None, why: str) -> np.ndarray:
    """The one pose of each file ``(len(files), 4, 4)``; a file holding another number is refused, ``why``."""
    poses = []
    for path in files:
        one, _, _ = _read_one(path, kind, argument, angle_unit)
        if len(one) != 1:
            raise InputError(f"{path}: holds {len(one)} poses, but {why}")
        poses.append(one[0])
    return np.array(poses)


def _length_unit(kind: str) -> str | None:
    """The length unit a pose format states (ViSP's files are in metres), else None."""
    return "m" if kind == "visp_yaml" else None


def read_poses(source: str, pose_format: str, *, angle_unit: str | None = None) -> tuple[np.ndarray, list[str] | None,
                                                                                       str | None]:
    """:func:`read_pose_source` as ``(poses (S, 4, 4), names or None, length unit or None)``."""
    read = read_pose_source(source, pose_format, angle_unit=angle_unit)
    return read.poses, read.names, read.length_unit


def _number_key(name: str) -> int | None:
    """The last run of digits in a file stem (``img_0007`` and ``pose7`` both give 7), or None."""
    runs = re.findall(r"\d+", name)
    return int(runs[-1]) if runs else None


def image_files(image_glob: str) -> list[Path]:
    """The images of ``--images``: a glob, or a folder (every image file in it), sorted with digits as numbers."""
    folder = Path(image_glob)
    if not _is_glob(image_glob) and folder.is_dir():
        images = [p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES]
        if not images:
            raise InputError(f"--images {image_glob}: the folder holds no image ({', '.join(IMAGE_SUFFIXES)})")
    else:
        images = [Path(p) for p in glob(image_glob)]
        if not images:
            raise InputError(f"--images {image_glob!r}: no file matches")
    return sorted(images, key=natural_key)


def pair(images: list[Path], read: PoseFile, source: str, image_source: str) -> tuple[np.ndarray, str]:
    """The pose of each image, and how they were paired (said in a phrase).

    By the ``image`` column (file name or stem: every image must be named); by the ``station`` column or the pose
    files' stems (every image's stem, or the last number in it, names a pose; when none does, in order); else in
    order (sorted image names, poses in file order; the counts must match).

    Raises
    ------
    InputError
        An image without its pose, some images named and some not, or counts that differ; the message says how
        to fix it.
    """
    names = read.names
    if names is not None:
        where = {"image": "the 'image' column", "station": "the 'station' column",
                 "file": "the pose files' names"}[read.pairing]
        found = _pair_by_name(images, names, read.pairing == "image")
        if found is not None:
            missing = [images[i].name for i, j in enumerate(found) if j is None]
            if missing and (read.pairing == "image" or len(missing) < len(images)):
                raise InputError(f"{source}: {len(missing)} of {len(images)} images have no pose named after them "
                                 f"in {where} (first {missing[0]}); name every image's pose, or, to pair in "
                                 "order, give as many poses as images without names")
            if not missing:
                unused = len(names) - len(set(found))
                extra = f"; {unused} pose(s) named after no image left out" if unused else ""
                return read.poses[found], f"by {where}{extra}"
        if read.pairing == "image":
            raise InputError(f"{source}: no pose row names image {images[0].name} (column 'image')")
    if len(read.poses) != len(images):
        raise InputError(f"{len(images)} images match {image_source!r} but {source} holds {len(read.poses)} poses; "
                         "images pair with poses "
                         "by sorted file name and pose order, so the counts must match (or name each pose's image "
                         "in an 'image' column)")
    how = "in order (sorted image names, poses in file order)"
    if names is not None:
        how += f"; {where} name none of the images"
    return read.poses, how


def _pair_by_name(images: list[Path], names: list[str], full_names: bool) -> list[int | None] | None:
    """For each image the index of the pose named after it (by name or stem, else by the number in it), or None
    when no image is named at all."""
    by_name: dict[str, int] = {}
    for i, name in enumerate(names):
        by_name.setdefault(name, i)
        by_name.setdefault(Path(name).stem, i)
    found = [by_name.get(p.name, by_name.get(p.stem)) for p in images]
    if all(j is None for j in found) and not full_names:
        numbers = [_number_key(n) for n in names]
        by_number = {n: i for i, n in enumerate(numbers) if n is not None}
        image_numbers = [_number_key(p.stem) for p in images]
        if len(by_number) == len(numbers) and len(set(image_numbers)) == len(images):
            found = [by_number.get(n) for n in image_numbers]
    return None if all(j is None for j in found) else found


def pair_images_with_poses(image_glob: str, poses_source: str, pose_format: str, *,
                           angle_unit: str | None = None) -> tuple[list[Path], np.ndarray, str | None, str]:
    """The images of ``image_glob`` (a glob or a folder) with their poses (:func:`pair`).

    Returns
    -------
    images : list of pathlib.Path
    poses : numpy.ndarray, shape (S, 4, 4)
        ``T_base_flange`` of each image.
    length_unit : str or None
        The unit the pose format defines, if any.
    pairing : str
        How the images were paired with the poses, in a phrase.
    """
    images = image_files(image_glob)
    read = read_pose_source(poses_source, pose_format, angle_unit=angle_unit)
    poses, how = pair(images, read, poses_source, image_glob)
    return images, poses, read.length_unit, how


def read_pair_list(list_file: str | Path) -> tuple[list[Path], list[str]]:
    """A list file pairing each image with its pose file: one ``IMAGE POSE_FILE`` per line (white space or a comma
    between; ``#`` comments), or a YAML or JSON list of ``{image: ..., pose: ...}`` mappings, at the top or as the
    file's one list (ROS-Industrial's ``cal_data.yaml``). Paths are relative to the list file. Returns the images and the
    pose files."""
    list_file = Path(list_file)
    if list_file.suffix.lower() in (".yaml", ".yml", ".json"):
        rows = _pair_mappings(list_file)
    else:
        rows = []
        for number, line in enumerate(_read_text(list_file).splitlines(), start=1):
            text = line.split("#", 1)[0].strip()
            if text:
                fields = [f for f in re.split(r"[\s,]+", text) if f]
                if len(fields) != 2:
                    raise InputError(f"{list_file}: line {number}: expected an image and its pose file, got "
                                     f"{text[:60]!r}")
                rows.append((f"line {number}", *fields))
    images, poses = [], []
    for where, image, pose in rows:
        image, pose = list_file.parent / image, list_file.parent / pose
        for path in (image, pose):
            if not path.is_file():
                raise InputError(f"{list_file}: {where}: no file {path}")
        images.append(image)
        poses.append(str(pose))
    if not images:
        raise InputError(f"{list_file}: lists no image")
    return images, poses


def _pair_mappings(list_file: Path) -> list[tuple[str, str, str]]:
    """``(where, image, pose)`` of a YAML or JSON list of image and pose mappings."""
    data = read_structured_file(list_file)
    if isinstance(data, dict):  # the one list of the file (ROS-Industrial's is under 'data', beside the settings)
        lists = [value for value in data.values() if isinstance(value, list)]
        data = lists[0] if len(lists) == 1 else None
    if not isinstance(data, list):
        raise InputError(f"{list_file}: expected a list of {{image: ..., pose: ...}} (at the top or as the one list "
                         "in the file)")
    rows = []
    for number, entry in enumerate(data, start=1):
        if not (isinstance(entry, dict) and isinstance(entry.get("image"), str) and isinstance(entry.get("pose"), str)):
            raise InputError(f"{list_file}: entry {number}: expected {{image: FILE, pose: FILE}}")
        rows.append((f"entry {number}", entry["image"], entry["pose"]))
    return rows


def pair_list_with_poses(list_file: str | Path, pose_format: str, *, angle_unit: str | None = None) \
        -> tuple[list[Path], np.ndarray, str | None, str]:
    """The images of a list file (:func:`read_pair_list`) with their poses, one file each; as
    :func:`pair_images_with_poses`."""
    images, files = read_pair_list(list_file)
    kind, argument, inverse = _parse_format(pose_format, angle_unit)
    poses = _one_pose_each([Path(f) for f in files], kind, argument, angle_unit, f"{list_file} pairs one image with it")
    if inverse:
        poses = invert_transform(poses)
    return images, poses, _length_unit(kind), f"by the list {list_file}"
