"""selfcal: target-free joint calibration of camera intrinsics and hand-eye transform.

The front door: a session in, a complete calibration out. Every frame, unit and name is in
docs/conventions.md; transforms are 4x4 arrays named ``T_<to>_<from>`` (``p_to = T_to_from @ p_from``).

Read a pose the way a controller writes it:

>>> from selfcal import pose_to_transform
>>> T_base_flange = pose_to_transform([600, 0, 800, 0, 0, 90], "kuka_abc", degrees=True)
>>> T_base_flange.round(6).tolist()[0]
[1.0, 0.0, 0.0, 600.0]

Calibrate a session (here the paper's simulated scene) and read the result:

>>> from selfcal import calibrate
>>> from selfcal.sim.paper import paper_world
>>> calibration = calibrate(paper_world().to_session(), "linear")
>>> round(calibration.intrinsics.fu, 6), str(calibration.verdict)
(800.0, 'good')
>>> calibration.T_camera_flange[:3, 3].round(6).tolist()  # the paper's pm, millimetres
[20.21, 13.57, 17.83]

Options are typed and checked once; bad ones are one-line :class:`InputError` messages:

>>> from selfcal import RefineOptions
>>> RefineOptions(distortion="k1k3")
Traceback (most recent call last):
...
selfcal.errors.InputError: unknown distortion model 'k1k3'; use one of none, k1, k1k2, k1k2p1p2 or auto (chosen from the data)

A session file on disk goes through :func:`load_session`; :func:`result_to_dict` gives what
``selfcal solve --json`` prints.
"""

from selfcal._version import __version__
from selfcal.camera import Distortion, DistortionModel, Intrinsics
from selfcal.errors import DegenerateError, InputError, SelfcalError
from selfcal.geometry import pose_to_transform, transform_to_pose
from selfcal.io.result_file import load_result, result_to_dict, save_result
from selfcal.io.session_file import load_session, write_session
from selfcal.fit_report import FitReport
from selfcal.motions import MotionKind, MotionPlan, Tolerances
from selfcal.noise import Loss, NoiseModel, RobotNoise
from selfcal.result import Calibration, CalibrationWarning, Method, Residuals, Uncertainty, Verdict, WarningKind
from selfcal.session import Session, Setup, Station
from selfcal.solvers import calibrate
from selfcal.solvers.options import Options, Prior, RefineOptions


__all__ = [
    "__version__", "Calibration", "CalibrationWarning", "DegenerateError", "Distortion", "DistortionModel", "FitReport",
    "InputError", "Intrinsics", "Loss", "Method", "MotionKind", "MotionPlan", "NoiseModel", "Options", "Prior",
    "RefineOptions", "Residuals", "RobotNoise", "SelfcalError", "Session", "Setup", "Station", "Tolerances",
    "Uncertainty", "Verdict", "WarningKind", "calibrate", "load_result", "load_session", "pose_to_transform",
    "result_to_dict", "save_result", "transform_to_pose", "write_session",
]
