"""Station classification relative to the reference, and the sign of the paper's b_i."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from selfcal.motions import Tolerances, classify_motions
from selfcal.session import Session, Station


def session_of(poses, unit="mm"):
    stations = tuple(Station(f"s{i}", T, np.zeros((2, 2))) for i, T in enumerate(poses))
    return Session(stations, "s0", unit, (100, 100))


def pose(rotvec_deg=(0, 0, 0), t=(0, 0, 0)):
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(rotvec_deg, degrees=True).as_matrix()
    T[:3, 3] = t
    return T


def test_kinds_and_tolerances():
    base = pose((30, -20, 10), (500, 100, 300))
    rot_small = base.copy()
    rot_small[:3, :3] = base[:3, :3] @ Rotation.from_rotvec([0, 0, 0.04], degrees=True).as_matrix()
    rot_small[:3, 3] += [10, 0, 0]
    turned = base.copy()
    turned[:3, :3] = base[:3, :3] @ Rotation.from_rotvec([0, 12, 0], degrees=True).as_matrix()
    turned[:3, 3] += [0, 0.03, 0]
    general = turned.copy()
    general[:3, 3] += [5, 0, 0]
    moved = base.copy()
    moved[:3, 3] += [0, 20, 0]
    motions = classify_motions(session_of([base, moved, rot_small, turned, general, base.copy()]))
    assert [m.kind for m in motions] == ["reference", "translation", "translation", "rotation", "general",
                                         "repeat"]
    strict = classify_motions(session_of([base, moved, rot_small, turned]),
                              tolerances=Tolerances(orientation_deg=0.01, position_mm=0.01))
    assert [m.kind for m in strict] == ["reference", "translation", "general", "general"]


def test_position_tolerance_follows_the_length_unit():
    base = pose((0, 0, 0), (0.5, 0.1, 0.3))
    turned = base.copy()
    turned[:3, :3] = Rotation.from_rotvec([0, 12, 0], degrees=True).as_matrix()
    turned[:3, 3] += [0, 3e-5, 0]  # 0.03 mm, in metres
    assert classify_motions(session_of([base, turned], unit="m"))[1].kind == "rotation"
    strict = Tolerances(position_mm=0.01)
    assert classify_motions(session_of([base, turned], unit="m"), tolerances=strict)[1].kind == "general"


def test_translation_b_is_the_reversed_flange_displacement_in_the_reference_flange_frame():
    base = pose((0, 0, 90), (100, 0, 0))  # flange x axis = base y axis
    moved = base.copy()
    moved[:3, 3] += [0, 10, 0]  # the flange moves +10 along its own x axis
    motion = classify_motions(session_of([base, moved]))[1]
    assert np.allclose(motion.b, [-10, 0, 0])
    assert np.allclose(motion.R, np.eye(3))


def test_rotation_R_maps_reference_flange_coordinates_to_station_flange_coordinates():
    base = pose((0, 0, 0), (0, 0, 0))
    turned = pose((0, 0, 90), (0, 0, 0))  # the flange turns +90 deg about z
    motion = classify_motions(session_of([base, turned]))[1]
    # A point on the reference flange's x axis is on the turned flange's -y axis.
    assert np.allclose(motion.R @ [1, 0, 0], [0, -1, 0])
