"""When a calibration fails: the common mistakes in reading a robot's poses tried, and the one that fits named.

A wrong pose convention or unit is not noise to be absorbed: a quaternion written ``x, y, z, qx, qy, qz, qw`` but
read as ``qw`` first turns every station's orientation by a different, large rotation, which a fit with robot
noise takes for degrees of "pose noise". :func:`diagnose` reads the recorded poses again as the usual mistakes
would have them — the poses inverted (``T_flange_base`` given for ``T_base_flange``), the lengths in the other unit,
and, from the numbers as the file wrote them (:class:`~selfcal.session.WrittenPoses`), the other quaternion order,
the angles in the other unit and the neighbouring Euler sequences — fits each with a quick robust refinement
(exact poses, ``k1``, a Huber loss, from the linear method) and names the reading whose residuals are
:data:`BETTER` times smaller than the session's own.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from selfcal.camera import Distortion, DistortionModel
from selfcal.errors import SelfcalError
from selfcal.fit_report import StartKind, StartReport
from selfcal.geometry import INVERSE_SUFFIX, invert_transform, parse_pose_convention, pose_to_transform
from selfcal.motions import MotionPlan, Tolerances
from selfcal.noise import Loss, NoiseModel
from selfcal.session import Session, Station
from selfcal.solvers.engine.model import ModelSpec
from selfcal.solvers.linear import solve_linear
from selfcal.solvers.refined.fit import Start, fit, summarise
from selfcal.units import LENGTH_UNITS_IN_MM

#: A reading is named when its residuals are this many times smaller than the session's own.
BETTER = 3.0
#: The quick fit: exact poses, a radial lens term, a Huber loss at this many pixels.
HUBER_PX = 3.0


def readings(session: Session) -> list[tuple[str, np.ndarray]]:
    """Every other reading of the recorded poses: ``(what to set, T_base_flange (S, 4, 4))``."""
    T = session.T_base_flange
    written = session.written
    convention = parse_pose_convention(written.convention) if written is not None else None
    if convention is None:
        how = "invert every flange pose"
    else:  # the same convention with the modifier toggled
        base = convention.name.removesuffix(INVERSE_SUFFIX)
        how = f"set pose_convention: {base if convention.inverse else base + INVERSE_SUFFIX}"
    inverted = "T_base_flange, the inverse of T_flange_base" if convention is not None and convention.inverse \
        else "T_flange_base, the inverse of T_base_flange"
    out = [(f"as {inverted}: {how}", invert_transform(T))]
    for unit, size in LENGTH_UNITS_IN_MM.items():
        if unit != session.length_unit:
            other = T.copy()
            other[:, :3, 3] *= size / LENGTH_UNITS_IN_MM[session.length_unit]
            out.append((f"with the lengths in {unit}: set units.length: {unit}", other))
    if written is None:
        return out
    degrees = written.angle_unit == "deg"
    suffix = INVERSE_SUFFIX if convention.inverse else ""
    alternatives = []
    if convention.kind in ("quat_wxyz", "quat_xyzw"):
        other = ("xyz_quat_xyzw" if convention.kind == "quat_wxyz" else "xyz_quat_wxyz") + suffix
        alternatives.append((f"as {other}: set pose_convention: {other}", other, degrees))
    if convention.uses_angle_unit:
        unit = "rad" if degrees else "deg"
        alternatives.append((f"with the angles in {unit}: set units.angle: {unit}", convention, not degrees))
    if convention.kind == "euler":
        seq = convention.euler_seq
        for neighbour in dict.fromkeys((seq[::-1], seq.swapcase(), seq[::-1].swapcase())):
            name = f"xyz_euler_{neighbour}{suffix}"
            alternatives.append((f"as {name}: set pose_convention: {name}", name, degrees))
    for label, how, in_degrees in alternatives:
        try:
            out.append((label, np.array([pose_to_transform(v, how, degrees=in_degrees) for v in written.values])))
        except SelfcalError:
            continue  # numbers that this reading refuses (a quaternion whose norm is not 1 read otherwise)
    return out


def _quality(session: Session, tolerances: Tolerances) -> float:
    """The robust image noise of a quick refinement of ``session`` from the linear method (a reading that needs the
    global search to start is not the quick fix this looks for); infinity when it cannot be calibrated so."""
    noise = NoiseModel(1.0, None, Loss.HUBER, HUBER_PX)
    try:
        with np.errstate(all="ignore"):
            linear = solve_linear(session, MotionPlan.of(session, tolerances))
            start = Start(linear.K, Distortion(), linear.T_mount_camera, (), StartReport(StartKind.LINEAR))
            spec = ModelSpec.of(noise, session.length_unit, distortion=DistortionModel.K1, setup=session.setup)
            value = summarise(fit(session, start, spec, noise, ftol=1e-6), session).robust_noise_px
    except (SelfcalError, np.linalg.LinAlgError, ValueError):
        return float("inf")
    return float(value) if np.isfinite(value) else float("inf")


def with_poses(session: Session, T_base_flange: np.ndarray) -> Session:
    """The session with other recorded poses (its written poses dropped: they no longer match)."""
    stations = tuple(Station(s.name, T, s.points_px, s.image) for s, T in zip(session.stations, T_base_flange))
    return replace(session, stations=stations, written=None)


def diagnose(session: Session, tolerances: Tolerances = Tolerances(), *, refused: bool = False) -> str | None:
    """The reading of the poses that fits :data:`BETTER` times better than the session's own, said in one phrase, or
    None when none does (or, the session calibrated but not from the linear method, when the two cannot be
    compared); ``refused``: the session's own calibration was refused or failed."""
    own = _quality(session, tolerances)
    if not np.isfinite(own) and not refused:
        return None
    best_label, best = None, float("inf")
    for label, T in readings(session):
        quality = _quality(with_poses(session, T), tolerances)
        if quality < best:
            best_label, best = label, quality
    if best_label is None or not np.isfinite(best) or not best * BETTER < own:
        return None
    if not np.isfinite(own):
        return f"the poses can be calibrated only read {best_label}"
    return f"the poses fit {own / best:.3g} times better read {best_label}"
