"""Robot pose files as data sets and controllers write them.

Formats (``selfcal extract --pose-format``):

* ``rowmajor4x4``: one line per image, 16 numbers (a row-major 4x4 ``T_base_flange``), as in
  RWHE-Calib's ``RobotPosesVec.txt``; the file carries no unit, so ``--units`` is required;
* ``visp_yaml``: one ViSP pose file per image (``rows: 6, cols: 1, data: [[tx], [ty], [tz], [tux], [tuy],
  [tuz]]``), metres and theta-u (a rotation vector in radians);
* ``csv:CONVENTION``: a CSV file with a header; the columns named as :data:`CSV_COLUMNS` gives for the
  convention (any order, case-insensitive), and optionally an ``image`` column that pairs each row with an
  image by file name. ``--units`` is required; conventions with angles need ``--angle-unit``.
"""

from __future__ import annotations

import csv
import io
import re
from glob import glob
from pathlib import Path

import numpy as np

from selfcal.errors import InputError
from selfcal.geometry import parse_pose_convention, pose_to_transform, transform_to_pose
from selfcal.io.structured import read_structured_file

POSE_FORMATS = ("rowmajor4x4", "visp_yaml", "csv:<convention>")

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


def pose_csv_text(names: list[str], poses: np.ndarray, convention: str, *, degrees: bool,
                  name_column: str = "station") -> str:
    """Poses ``(S, 4, 4)`` as a CSV with a header (``name_column`` and the convention's columns), as
    :func:`read_pose_csv` reads it."""
    handle = io.StringIO()
    writer = csv.writer(handle, lineterminator="\n")
    writer.writerow([name_column, *csv_columns(convention)])
    for name, T in zip(names, poses):
        writer.writerow([name, *(f"{v:.9g}" for v in transform_to_pose(T, convention, degrees=degrees))])
    return handle.getvalue()


def read_rowmajor4x4(path: str | Path) -> np.ndarray:
    """One row-major 4x4 ``T_base_flange`` per line (16 numbers, any white space), e.g. RWHE-Calib's
    ``RobotPosesVec.txt``. Returns ``(S, 4, 4)`` in the file's length unit."""
    path = Path(path)
    poses = []
    try:
        lines = path.read_text().splitlines()
    except OSError as error:
        raise InputError(f"{path}: cannot read the file ({error.strerror})") from None
    for number, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        try:
            values = [float(v) for v in line.replace(",", " ").split()]
            poses.append(pose_to_transform(values, "matrix", degrees=True))
        except (ValueError, InputError) as error:
            raise InputError(f"{path}: line {number}: {error}") from None
    if not poses:
        raise InputError(f"{path}: no poses")
    return np.array(poses)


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


def read_pose_csv(path: str | Path, convention: str, *, degrees: bool) -> tuple[np.ndarray, list[str] | None]:
    """Read a CSV pose file; returns the poses ``(S, 4, 4)`` and the ``image`` column (or None)."""
    path = Path(path)
    columns = csv_columns(convention)
    try:
        with path.open(newline="") as handle:
            rows = list(csv.reader(handle))
    except OSError as error:
        raise InputError(f"{path}: cannot read the file ({error.strerror})") from None
    if not rows:
        raise InputError(f"{path}: empty file")
    header = [h.strip().lower() for h in rows[0]]
    missing = [c for c in columns if c not in header]
    if missing:
        raise InputError(f"{path}: the header {','.join(rows[0])!r} lacks column(s) {', '.join(missing)}; "
                         f"a {convention} pose has the columns {','.join(columns)} (and optionally image)")
    index = [header.index(c) for c in columns]
    image_column = header.index("image") if "image" in header else None
    poses, names = [], []
    for number, row in enumerate(rows[1:], start=2):
        if not any(cell.strip() for cell in row):
            continue
        try:
            values = [float(row[i]) for i in index]
            poses.append(pose_to_transform(values, convention, degrees=degrees))
        except (ValueError, IndexError):
            raise InputError(f"{path}: line {number}: expected numbers in columns {', '.join(columns)}") from None
        except InputError as error:
            raise InputError(f"{path}: line {number}: {error}") from None
        if image_column is not None:
            names.append(row[image_column].strip())
    if not poses:
        raise InputError(f"{path}: no poses")
    return np.array(poses), (names if image_column is not None else None)


def read_poses(source: str, pose_format: str, *, angle_unit: str | None = None) -> tuple[np.ndarray, list[str] | None,
                                                                                       str | None]:
    """Read robot poses in any supported format.

    Parameters
    ----------
    source : str
        A file, or for ``visp_yaml`` a glob pattern of per-pose files (sorted naturally).
    pose_format : str
        ``rowmajor4x4``, ``visp_yaml`` or ``csv:CONVENTION``.
    angle_unit : str, optional
        ``deg`` or ``rad`` for CSV conventions with angles.

    Returns
    -------
    poses : numpy.ndarray, shape (S, 4, 4)
    image_names : list of str or None
        File names to pair with, when the format names them (CSV ``image`` column).
    length_unit : str or None
        The unit the format defines (``m`` for ViSP), None when the file does not say.
    """
    if pose_format == "rowmajor4x4":
        return read_rowmajor4x4(source), None, None
    if pose_format == "visp_yaml":
        files = sorted(glob(source), key=natural_key) if any(ch in source for ch in "*?[") else [source]
        if not files:
            raise InputError(f"--poses {source!r}: no file matches")
        return np.array([read_visp_pose(f) for f in files]), None, "m"
    if pose_format.startswith("csv:"):
        convention = pose_format[4:]
        parsed = parse_pose_convention(convention)
        if parsed.uses_angle_unit and angle_unit is None:
            raise InputError(f"--pose-format {pose_format}: the poses carry angles; say their unit with "
                             "--angle-unit deg or --angle-unit rad")
        poses, names = read_pose_csv(source, convention, degrees=angle_unit != "rad")
        return poses, names, None
    raise InputError(f"unknown pose format {pose_format!r}; use one of {', '.join(POSE_FORMATS)}")


def pair_images_with_poses(image_glob: str, poses_source: str, pose_format: str, *,
                           angle_unit: str | None = None) -> tuple[list[Path], np.ndarray, str | None]:
    """The images matching ``image_glob`` with their poses.

    Images are sorted by name with digits as numbers; they pair with the poses by the CSV's ``image``
    column when it has one (by file name or stem), else in line order, and then the counts must match.

    Returns
    -------
    images : list of pathlib.Path
    poses : numpy.ndarray, shape (S, 4, 4)
        ``T_base_flange`` of each image.
    length_unit : str or None
        The unit the pose format defines, if any.

    Raises
    ------
    InputError
        No image matches, an image has no pose, or the counts differ.
    """
    images = sorted((Path(p) for p in glob(image_glob)), key=natural_key)
    if not images:
        raise InputError(f"--images {image_glob!r}: no file matches")
    poses, names, unit = read_poses(poses_source, pose_format, angle_unit=angle_unit)
    if names is not None:
        by_name = {name: i for i, name in enumerate(names)}
        missing = [p.name for p in images if p.name not in by_name and p.stem not in by_name]
        if missing:
            raise InputError(f"{poses_source}: no pose row names image {missing[0]} (column 'image')")
        poses = np.array([poses[by_name.get(p.name, by_name.get(p.stem))] for p in images])
    elif len(poses) != len(images):
        raise InputError(f"{len(images)} images match {image_glob!r} but {poses_source} holds {len(poses)} poses; "
                         "images pair with poses by sorted file name and line order, so the counts must match")
    return images, poses, unit
