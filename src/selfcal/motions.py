"""Robot motions relative to the reference station, and their classification.

For the reference flange pose ``T_base_flange_0`` and a station's ``T_base_flange_j``, the motion is

    T_flangej_flange0 = inv(T_base_flange_j) @ T_base_flange_0 = [[R_j, b_j], [0, 1]]

which maps a static scene point's flange coordinates at the reference to its flange coordinates at
station ``j``: ``X_h_j = R_j X_h_0 + b_j``. This is the paper's motion: ``b_j`` of eq. (6) for a pure
translation, ``R_j`` of eq. (18) for a pure rotation, and ``(R_j, b_j)`` of eq. (23) for a general motion
(derivation in docs/conventions.md).

An eye-to-hand session's motions are those of its mount (the base) in its scene frame (the flange),
``T_flange_base`` (:attr:`selfcal.session.Session.T_scene_mount`): the same equations, with the motion words read
as docs/conventions.md says.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from selfcal._compat import StrEnum

import numpy as np

from selfcal.errors import InputError
from selfcal.geometry import invert_transform, rotation_angle_deg
from selfcal.session import Session
from selfcal.units import mm_to_length

#: Default largest orientation change (degrees) of a station still treated as a pure translation.
ORIENTATION_TOLERANCE_DEG = 0.05
#: Default largest flange-origin displacement (millimetres) of a station still treated as a pure rotation.
POSITION_TOLERANCE_MM = 0.05


class MotionKind(StrEnum):
    """What a station's motion from the reference is."""

    REFERENCE = "reference"
    TRANSLATION = "translation"  # the flange orientation kept
    ROTATION = "rotation"  # about the flange origin
    GENERAL = "general"
    REPEAT = "repeat"  # back at the reference pose within both tolerances: no motion at all


#: The group name of each kind in results (``translations``, ...); the reference has none.
GROUP_NAMES = {MotionKind.TRANSLATION: "translations", MotionKind.ROTATION: "rotations",
               MotionKind.GENERAL: "general", MotionKind.REPEAT: "repeats"}


@dataclass(frozen=True)
class Tolerances:
    """When a station counts as a pure translation or a pure rotation.

    Attributes
    ----------
    orientation_deg : float
        A station whose flange orientation differs from the reference by at most this angle is a pure
        translation.
    position_mm : float
        Otherwise, a station whose flange origin is within this distance of the reference's is a pure
        rotation about the flange origin; anything else is a general motion.
    """

    orientation_deg: float = ORIENTATION_TOLERANCE_DEG
    position_mm: float = POSITION_TOLERANCE_MM

    def __post_init__(self):
        for name in ("orientation_deg", "position_mm"):
            value = getattr(self, name)
            if not 0 <= value < np.inf:
                raise InputError(f"tolerance {name} must be a finite number of at least 0, got {value}")


@dataclass(frozen=True)
class Motion:
    """The motion from the reference station to one station.

    Attributes
    ----------
    name : str
        Station name.
    index : int
        Station index in the session.
    kind : MotionKind
    T_flange_flangeref : numpy.ndarray, shape (4, 4)
        ``T_flangej_flangeref``: reference-flange coordinates to this station's flange coordinates.
    angle_deg : float
        Rotation angle of the motion.
    displacement : float
        Distance the flange origin moved, in the session's length unit.
    """

    name: str
    index: int
    kind: MotionKind
    T_flange_flangeref: np.ndarray
    angle_deg: float
    displacement: float

    @property
    def R(self) -> np.ndarray:
        """The paper's ``R_j`` (3, 3)."""
        return self.T_flange_flangeref[:3, :3]

    @property
    def b(self) -> np.ndarray:
        """The paper's ``b_j`` (3,), in the session's length unit."""
        return self.T_flange_flangeref[:3, 3]

    @property
    def b_for_mount(self) -> np.ndarray:
        """``b_j`` of eq. (22)-(23): zero for a pure rotation (the paper's eq. 22), ``b_j`` otherwise."""
        return np.zeros(3) if self.kind == MotionKind.ROTATION else self.b


def classify_poses(T_base_flange: np.ndarray, reference_index: int, length_unit: str, *,
                   names: list[str] | None = None, tolerances: Tolerances = Tolerances()) -> list[Motion]:
    """Classify every pose's motion relative to the reference pose.

    Parameters
    ----------
    T_base_flange : numpy.ndarray, shape (S, 4, 4)
        Flange poses, translations in ``length_unit``.
    reference_index : int
    length_unit : str
        ``"mm"`` or ``"m"``.
    names : list of str, optional
        Station names (default: the indices).
    tolerances : Tolerances

    Returns
    -------
    list of Motion
        One per pose, in order; the reference has kind ``reference``.
    """
    position_tol = mm_to_length(tolerances.position_mm, length_unit)
    names = names or [str(i) for i in range(len(T_base_flange))]
    T_base_flangeref = T_base_flange[reference_index]
    motions = []
    for index, T_base_flange_j in enumerate(T_base_flange):
        T_flange_flangeref = invert_transform(T_base_flange_j) @ T_base_flangeref
        angle = rotation_angle_deg(T_flange_flangeref[:3, :3])
        displacement = float(np.linalg.norm(T_base_flange_j[:3, 3] - T_base_flangeref[:3, 3]))
        if index == reference_index:
            kind = MotionKind.REFERENCE
        elif angle <= tolerances.orientation_deg and displacement <= position_tol:
            kind = MotionKind.REPEAT
        elif angle <= tolerances.orientation_deg:
            kind = MotionKind.TRANSLATION
        elif displacement <= position_tol:
            kind = MotionKind.ROTATION
        else:
            kind = MotionKind.GENERAL
        motions.append(Motion(names[index], index, kind, T_flange_flangeref, angle, displacement))
    return motions


@dataclass(frozen=True)
class MotionPlan:
    """A session's motions, classified once: what every method and check reads.

    Attributes
    ----------
    motions : tuple of Motion
        One per station, in session order.
    reference_index : int
    tolerances : Tolerances
        The tolerances the motions were classified with.
    length_unit : str
        The unit of the motions' translations.
    """

    motions: tuple[Motion, ...]
    reference_index: int
    tolerances: Tolerances = field(default_factory=Tolerances)
    length_unit: str = "mm"

    @classmethod
    def of(cls, session: Session, tolerances: Tolerances = Tolerances()) -> MotionPlan:
        """Classify every station of ``session`` relative to its reference station (the motions of its mount in
        its scene frame)."""
        motions = classify_poses(session.T_scene_mount, session.reference_index, session.length_unit,
                                 names=session.names, tolerances=tolerances)
        return cls(tuple(motions), session.reference_index, tolerances, session.length_unit)

    def of_kind(self, *kinds: MotionKind) -> list[Motion]:
        """The motions of the given kinds, in session order."""
        return [m for m in self.motions if m.kind in kinds]

    @property
    def translations(self) -> list[Motion]:
        """The pure translations."""
        return self.of_kind(MotionKind.TRANSLATION)

    @property
    def rotating(self) -> list[Motion]:
        """The motions that rotate the flange: pure rotations and general motions."""
        return self.of_kind(MotionKind.ROTATION, MotionKind.GENERAL)

    def groups(self) -> dict[str, tuple[str, ...]]:
        """Station names by group: ``{"translations": ..., "rotations": ..., "general": ..., "repeats": ...}``."""
        return {group: tuple(m.name for m in self.motions if m.kind == kind) for kind, group in GROUP_NAMES.items()}


def classify_motions(session: Session, *, tolerances: Tolerances = Tolerances()) -> list[Motion]:
    """Classify every station's motion relative to the session's reference station (see :func:`classify_poses`)."""
    return list(MotionPlan.of(session, tolerances).motions)
