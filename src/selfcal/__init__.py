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

from __future__ import annotations

import importlib

from selfcal._version import __version__

#: Each public name and the module it comes from. They are imported on first use (PEP 562), so that
#: ``import selfcal.errors`` or the command line's start does not import scipy and every solver.
_PUBLIC = {
    "Distortion": "selfcal.camera", "DistortionModel": "selfcal.camera", "Intrinsics": "selfcal.camera",
    "DegenerateError": "selfcal.errors", "InputError": "selfcal.errors", "SelfcalError": "selfcal.errors",
    "pose_to_transform": "selfcal.geometry", "transform_to_pose": "selfcal.geometry",
    "load_result": "selfcal.io.result_file", "result_to_dict": "selfcal.io.result_file",
    "save_result": "selfcal.io.result_file",
    "load_session": "selfcal.io.session_file", "write_session": "selfcal.io.session_file",
    "FitReport": "selfcal.fit_report",
    "MotionKind": "selfcal.motions", "MotionPlan": "selfcal.motions", "Tolerances": "selfcal.motions",
    "Loss": "selfcal.noise", "NoiseModel": "selfcal.noise", "RobotNoise": "selfcal.noise",
    "Calibration": "selfcal.result", "CalibrationWarning": "selfcal.result", "Method": "selfcal.result",
    "Residuals": "selfcal.result", "Uncertainty": "selfcal.result", "Verdict": "selfcal.result",
    "WarningKind": "selfcal.result",
    "Session": "selfcal.session", "Setup": "selfcal.session", "Station": "selfcal.session",
    "calibrate": "selfcal.solvers",
    "Options": "selfcal.solvers.options", "Prior": "selfcal.solvers.options",
    "RefineOptions": "selfcal.solvers.options",
}

__all__ = ["__version__", *sorted(_PUBLIC)]


def __getattr__(name: str):
    if name not in _PUBLIC:
        raise AttributeError(f"module 'selfcal' has no attribute {name!r}")
    value = getattr(importlib.import_module(_PUBLIC[name]), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_PUBLIC))
