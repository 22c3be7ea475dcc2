"""The result of a calibration, as every method returns it: complete and immutable.

:class:`Calibration` holds typed sub-records: :class:`Residuals`, :class:`Uncertainty`, the
:class:`~selfcal.fit_report.FitReport` of method ``refined``, :class:`Downweighted` observations and
:class:`CalibrationWarning` with a :class:`WarningKind`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from selfcal._compat import StrEnum
from typing import TYPE_CHECKING

import numpy as np

from selfcal.camera import Distortion, Intrinsics
from selfcal.errors import parse_choice
from selfcal.fit_report import FitReport, Outlier, Prediction, ResidualStructure
from selfcal.geometry import invert_transform, transform_to_pose
from selfcal.plain import array, finite, matrix_to_list, number
from selfcal.records import from_plain, to_plain
from selfcal.session import Setup

if TYPE_CHECKING:
    from selfcal.session import Session


class SetupError(AttributeError):
    """A transform or point set asked of a calibration of the other set-up (``T_flange_camera`` of an
    eye-to-hand calibration)."""


class Method(StrEnum):
    """The calibration methods."""

    SUN2017 = "sun2017"  # the paper's linear method, exactly
    LINEAR = "linear"  # the paper's equations without its equal-depth assumption
    REFINED = "refined"  # maximum likelihood on the reprojection error

    @classmethod
    def parse(cls, value) -> Method:
        return parse_choice(cls, value, "method")


class Verdict(StrEnum):
    """How far a calibration can be trusted (see :mod:`selfcal.solvers.judge.verdict`)."""

    GOOD = "good"
    POOR = "poor"
    FAILED = "failed"


class WarningKind(StrEnum):
    """What a warning is about, so that code can select warnings without reading their text."""

    REPEAT = "repeat"  # a station at the reference pose
    OUTSIDE_IMAGE = "outside-image"  # image points outside the image
    UNUSED_POINTS = "unused-points"  # points the method could not use
    BEHIND_CAMERA = "behind-camera"  # the solution puts points behind the camera
    NOISE_NOT_ESTIMATED = "noise-not-estimated"  # robot_noise="auto" could not separate a noise group
    PLAN = "plan"  # a questionable motion plan, with the accuracy the plan is predicted to reach
    OUTLIER = "outlier"  # an observation that fails the outlier test (left out, or left over)
    STRUCTURE = "residual-structure"  # structure in the residuals that modelling it predicted no better
    LENS = "lens-sensitivity"  # an equally predictive lens model that moves the parameters beyond their errors
    UNKNOWN = "unknown"  # read from a result file of selfcal 0.1, which wrote no warning kinds


@dataclass(frozen=True)
class CalibrationWarning:
    """A warning about a calibration: its kind and a message for a person."""

    kind: WarningKind
    message: str

    def __str__(self) -> str:
        return self.message


#: Names a warning lists before it counts the rest.
LISTED_NAMES = 10


def listed(names: list[str] | tuple[str, ...], limit: int = LISTED_NAMES) -> str:
    """``a, b, c`` for a warning, the names after the first ``limit`` counted: ``a, b, ... and 12 more``."""
    shown = ", ".join(names[:limit])
    return shown if len(names) <= limit else f"{shown} and {len(names) - limit} more"


@dataclass(frozen=True)
class Uncertainty:
    """A covariance of the calibration parameters in reporting units.

    Attributes
    ----------
    names : tuple of str
        Parameter names; rotations carry ``_deg``.
    covariance : numpy.ndarray, shape (n, n)
    condition : float
        Condition number of the column-scaled normal matrix the covariance came from.
    """

    names: tuple[str, ...]
    covariance: np.ndarray
    condition: float

    def as_dict(self) -> dict:
        return {"parameters": list(self.names), "matrix": matrix_to_list(self.covariance), "condition": self.condition}

    @classmethod
    def from_dict(cls, data: dict) -> Uncertainty:
        return cls(tuple(data["parameters"]), array(data["matrix"]), number(data.get("condition")))

    @property
    def std(self) -> dict[str, float]:
        """Standard deviation of each parameter."""
        return dict(zip(self.names, np.sqrt(np.clip(np.diag(self.covariance), 0, None)).tolist()))

    def _block_norm(self, prefix: str) -> float:
        index = [i for i, n in enumerate(self.names) if n.startswith(prefix)]
        return float(np.sqrt(np.trace(self.covariance[np.ix_(index, index)])))

    @property
    def rotation_std_deg(self) -> float:
        """RMS of the hand-eye rotation angle error: sqrt of the trace of the rotation block, degrees."""
        return self._block_norm("rotation_")

    @property
    def translation_std(self) -> float:
        """RMS of the hand-eye translation error vector's length: sqrt of the trace of its block."""
        return self._block_norm("translation_")



@dataclass(frozen=True)
class Downweighted:
    """An observation a robust loss down-weighted."""

    station: str
    point: str
    residual_px: float
    weight: float


@dataclass(frozen=True)
class Residuals:
    """Reprojection residuals of a calibration, in pixels.

    Attributes
    ----------
    rms_px : float
        RMS over every image coordinate.
    max_px : float
        Largest residual vector length.
    per_station, per_point : dict of str to float
        RMS over each station's and each point's coordinates.
    count : int
        Number of observations (image points).
    """

    rms_px: float
    max_px: float
    per_station: dict[str, float]
    per_point: dict[str, float]
    count: int

    @classmethod
    def from_observations(cls, residual_px: np.ndarray, station: np.ndarray, point: np.ndarray,
                          session: Session) -> Residuals:
        """Summarise residuals ``(M, 2)`` of observations at ``station (M,)``, ``point (M,)`` indices."""
        squared = np.sum(residual_px**2, axis=1)

        def rms_by(index, names):
            counts = np.bincount(index, minlength=len(names))
            sums = np.bincount(index, weights=squared, minlength=len(names))
            return {names[i]: float(np.sqrt(sums[i] / counts[i] / 2)) for i in np.flatnonzero(counts)}

        return cls(rms_px=float(np.sqrt(squared.mean() / 2)), max_px=float(np.sqrt(squared.max())),
                   per_station=rms_by(station, session.names), per_point=rms_by(point, session.point_names),
                   count=int(len(squared)))



@dataclass(frozen=True)
class Calibration:
    """Camera intrinsics and hand-eye transform estimated from one session.

    :func:`selfcal.solvers.calibrate` returns it complete (residuals, plan warnings and verdict filled in);
    a method returns it without the verdict, and ``dataclasses.replace`` adds what comes after.

    Attributes
    ----------
    method : Method
        The method that produced it.
    intrinsics : Intrinsics
    T_mount_camera : numpy.ndarray, shape (4, 4)
        Camera pose in the frame it is mounted in, translation in ``length_unit``: ``T_flange_camera``
        (``p_flange = T_flange_camera @ p_camera``) for an eye-in-hand session, ``T_base_camera`` for an
        eye-to-hand one. Read it by its name through :attr:`T_flange_camera` or :attr:`T_base_camera`.
    length_unit : str
    reference : str
        The reference station.
    motion_groups : dict of str to tuple of str
        Station names by motion kind: ``translations``, ``rotations``, ``general`` and ``repeats``
        (stations at the reference pose).
    warnings : tuple of CalibrationWarning
    distortion : Distortion
        Estimated lens distortion (OpenCV's model; ``none`` for the linear methods).
    uncertainty : Uncertainty or None
        Covariance of the calibration parameters (method ``refined``).
    residuals : Residuals or None
        Reprojection residuals.
    downweighted : tuple of Downweighted
        Observations a robust loss down-weighted, largest first.
    points_scene : numpy.ndarray or None, shape (N, 3)
        Estimated points in the frame they are fixed in (NaN for points the method could not place): the
        base frame for eye-in-hand (:attr:`points_base`), the flange frame for eye-to-hand (:attr:`points_flange`).
    fit : FitReport or None
        Facts about the refinement (method ``refined``).
    verdict : Verdict or None
        ``good``, ``poor`` or ``failed`` (None until judged).
    verdict_reasons : tuple of str
    image_size : tuple of int or None
        ``(width, height)`` in pixels of the session's images (filled in by ``calibrate``).
    point_names : tuple of str
        The session's point labels, in the order of ``points_scene``.
    session_source : str or None
        The file of the session, when it came from one.
    prediction : Prediction or None
        The expected error at a new pose: the cross-validated prediction of held-out stations (None where the
        session has too few stations to tell).
    setup : Setup
        ``eye-in-hand`` or ``eye-to-hand`` (the camera fixed in the cell, the points on the gripper).
    """

    method: Method
    intrinsics: Intrinsics
    T_mount_camera: np.ndarray
    length_unit: str
    reference: str
    motion_groups: dict[str, tuple[str, ...]]
    warnings: tuple[CalibrationWarning, ...] = ()
    distortion: Distortion = field(default_factory=Distortion)
    uncertainty: Uncertainty | None = None
    residuals: Residuals | None = None
    downweighted: tuple[Downweighted, ...] = ()
    points_scene: np.ndarray | None = None
    fit: FitReport | None = None
    verdict: Verdict | None = None
    verdict_reasons: tuple[str, ...] = ()
    image_size: tuple[int, int] | None = None
    point_names: tuple[str, ...] = ()
    session_source: str | None = None
    prediction: Prediction | None = None
    setup: Setup = Setup.EYE_IN_HAND

    @property
    def K(self) -> np.ndarray:
        """The 3x3 camera matrix."""
        return self.intrinsics.K

    @property
    def mount_frame(self) -> str:
        """The frame the camera is fixed in: ``flange`` (eye-in-hand) or ``base`` (eye-to-hand)."""
        return self.setup.mount_frame

    @property
    def points_frame(self) -> str:
        """The frame the points are fixed in: ``base`` (eye-in-hand) or ``flange`` (eye-to-hand)."""
        return self.setup.scene_frame

    def _for(self, setup: Setup, name: str, value):
        if self.setup != setup:
            other = {"T_flange_camera": "T_base_camera", "T_camera_flange": "T_camera_base",
                     "points_base": "points_flange"}
            other.update({v: k for k, v in other.items()})
            raise SetupError(f"an {self.setup} calibration has no {name}; read {other[name]} (or T_mount_camera, "
                             "points_scene, which hold either)")
        return value

    @property
    def T_flange_camera(self) -> np.ndarray:
        """Camera pose in the flange frame, ``p_flange = T_flange_camera @ p_camera`` (eye-in-hand only)."""
        return self._for(Setup.EYE_IN_HAND, "T_flange_camera", self.T_mount_camera)

    @property
    def T_camera_flange(self) -> np.ndarray:
        """The paper's ``(Rm, pm)``: ``X_camera = Rm X_flange + pm`` (eye-in-hand only)."""
        return invert_transform(self.T_flange_camera)

    @property
    def T_base_camera(self) -> np.ndarray:
        """Camera pose in the robot base frame, ``p_base = T_base_camera @ p_camera`` (eye-to-hand only)."""
        return self._for(Setup.EYE_TO_HAND, "T_base_camera", self.T_mount_camera)

    @property
    def T_camera_base(self) -> np.ndarray:
        """The inverse of :attr:`T_base_camera` (eye-to-hand only)."""
        return invert_transform(self.T_base_camera)

    @property
    def points_base(self) -> np.ndarray | None:
        """The scene points in the base frame, ``(N, 3)`` (eye-in-hand only)."""
        return self._for(Setup.EYE_IN_HAND, "points_base", self.points_scene)

    @property
    def points_flange(self) -> np.ndarray | None:
        """The points on the gripper in the flange frame, ``(N, 3)`` (eye-to-hand only)."""
        return self._for(Setup.EYE_TO_HAND, "points_flange", self.points_scene)

    def to_opencv(self) -> OpenCVCalibration:
        """The calibration as OpenCV's functions take it (``cv2.undistortPoints``, ``cv2.projectPoints``, the
        output of ``cv2.calibrateHandEye``: ``R/t_cam2gripper`` eye-in-hand, ``R/t_cam2base`` eye-to-hand);
        translation in ``length_unit``."""
        R, t = self.T_mount_camera[:3, :3].copy(), self.T_mount_camera[:3, 3:].copy()
        hand_eye = ({"R_cam2base": R, "t_cam2base": t} if self.setup == Setup.EYE_TO_HAND
                    else {"R_cam2gripper": R, "t_cam2gripper": t})
        return OpenCVCalibration(camera_matrix=self.K, dist_coeffs=np.append(self.distortion.vector, 0.0),
                                 image_size=self.image_size, **hand_eye)

    def to_dict(self) -> dict:
        """The calibration as plain JSON values: the body of a ``selfcal-result/1`` file
        (:mod:`selfcal.io.result_file` adds the file's header). NaN is written ``null``."""
        uncertainty = self.uncertainty
        points = {}
        if self.points_scene is not None:
            names = self.point_names or [str(k) for k in range(len(self.points_scene))]
            points = {name: p.tolist() for name, p in zip(names, self.points_scene) if np.all(np.isfinite(p))}
        pose = transform_to_pose(self.T_mount_camera, "xyz_quat_xyzw", degrees=True)
        mount = self.mount_frame
        return finite({
            "method": str(self.method),
            "setup": str(self.setup),
            "units": {"length": self.length_unit, "angle": "deg"},
            "image_size": None if self.image_size is None else [int(v) for v in self.image_size],
            "intrinsics": self.intrinsics.as_dict(),
            "K": matrix_to_list(self.K),
            f"T_{mount}_camera": matrix_to_list(self.T_mount_camera),
            f"T_camera_{mount}": matrix_to_list(invert_transform(self.T_mount_camera)),
            f"T_{mount}_camera_xyz_quat_xyzw": {"translation": pose[:3], "quaternion_xyzw": pose[3:]},
            "stations": {"reference": self.reference,
                         **{group: list(names) for group, names in self.motion_groups.items()}},
            "distortion": {"model": str(self.distortion.model),
                           **dict(zip(("k1", "k2", "p1", "p2"), self.distortion.vector.tolist())),
                           "opencv": self.to_opencv().dist_coeffs.tolist()},
            "std_errors": None if uncertainty is None else uncertainty.std,
            "covariance": None if uncertainty is None else uncertainty.as_dict(),
            "residuals": to_plain(self.residuals),
            "prediction": to_plain(self.prediction),
            "verdict": None if self.verdict is None else str(self.verdict),
            "verdict_reasons": list(self.verdict_reasons),
            "downweighted": to_plain(self.downweighted),
            "point_names": list(self.point_names),
            f"points_{self.points_frame}": points,
            "fit": {} if self.fit is None else self.fit.as_dict(),
            "warnings": [w.message for w in self.warnings],
            "warning_kinds": [str(w.kind) for w in self.warnings],
        })

    @classmethod
    def from_dict(cls, data: dict) -> Calibration:
        """The inverse of :meth:`to_dict`; also reads the result files of selfcal 0.1 (without image size,
        point names or warning kinds). Raises KeyError or ValueError on content that is not a result."""
        stations = dict(data["stations"])
        reference = stations.pop("reference")
        kinds = data.get("warning_kinds") or [None] * len(data.get("warnings", ()))
        point_names = tuple(data.get("point_names") or ())
        setup = Setup(data.get("setup", Setup.EYE_IN_HAND))
        mount, points_frame = ("base", "flange") if setup == Setup.EYE_TO_HAND else ("flange", "base")
        points = data.get(f"points_{points_frame}") or {}
        points_scene = None
        if points:
            names = point_names or tuple(points)
            points_scene = np.array([points.get(name, [np.nan] * 3) for name in names], dtype=float)
        covariance = data.get("covariance")
        if covariance is not None and "condition" not in covariance:
            covariance = {**covariance, "condition": None}
        distortion = data.get("distortion") or {}
        return cls(
            method=Method(data["method"]), intrinsics=Intrinsics(**{k: number(v) for k, v in data["intrinsics"].items()}),
            T_mount_camera=array(data[f"T_{mount}_camera"]), length_unit=data["units"]["length"], reference=reference,
            motion_groups={group: tuple(names) for group, names in stations.items()},
            warnings=tuple(CalibrationWarning(WarningKind(kind) if kind else WarningKind.UNKNOWN, message)
                           for kind, message in zip(kinds, data.get("warnings", ()))),
            distortion=Distortion.from_dict({k: number(distortion.get(k)) for k in ("k1", "k2", "p1", "p2")},
                                            distortion.get("model", "none")),
            uncertainty=None if covariance is None else Uncertainty.from_dict(covariance),
            residuals=None if data.get("residuals") is None else from_plain(Residuals, data["residuals"], "residuals"),
            prediction=None if data.get("prediction") is None else from_plain(Prediction, data["prediction"], "prediction"),
            downweighted=tuple(from_plain(Downweighted, d, "downweighted") for d in data.get("downweighted", ())),
            points_scene=points_scene, fit=FitReport.from_dict(data["fit"]) if data.get("fit") else None,
            verdict=None if data.get("verdict") is None else Verdict(data["verdict"]),
            verdict_reasons=tuple(data.get("verdict_reasons", ())),
            image_size=None if data.get("image_size") is None else tuple(int(v) for v in data["image_size"]),
            point_names=point_names, setup=setup)


@dataclass(frozen=True)
class OpenCVCalibration:
    """A calibration in OpenCV's terms (see :meth:`Calibration.to_opencv`).

    Attributes
    ----------
    camera_matrix : numpy.ndarray, shape (3, 3)
    dist_coeffs : numpy.ndarray, shape (5,)
        ``k1, k2, p1, p2, k3`` (``k3`` is 0: selfcal does not estimate it).
    image_size : tuple of int or None
        ``(width, height)``.
    R_cam2gripper : numpy.ndarray or None, shape (3, 3)
        Eye-in-hand: the rotation of ``T_flange_camera`` (``cv2.calibrateHandEye``'s output names).
    t_cam2gripper : numpy.ndarray or None, shape (3, 1)
        Eye-in-hand: the camera origin in the flange frame, in the calibration's length unit.
    R_cam2base, t_cam2base : numpy.ndarray or None
        Eye-to-hand: ``T_base_camera``'s rotation and translation, what ``cv2.calibrateHandEye`` returns when given
        the inverted gripper poses (``R_base2gripper``, ``t_base2gripper``), as OpenCV's documentation says.
    """

    camera_matrix: np.ndarray
    dist_coeffs: np.ndarray
    image_size: tuple[int, int] | None
    R_cam2gripper: np.ndarray | None = None
    t_cam2gripper: np.ndarray | None = None
    R_cam2base: np.ndarray | None = None
    t_cam2base: np.ndarray | None = None
