"""Planning the robot's stations before it moves: candidate poses that keep the points in view under wrong
guesses, their Fisher information, an exchange design on the Cramér-Rao bound, and the check of a pose list
the user already has. Everything here works in millimetres; :mod:`selfcal.planning.plan_file` converts.

>>> import numpy as np
>>> from selfcal.planning import Bounds, Guesses, Target, make_plan
>>> from selfcal.solvers.engine.model import ModelSpec
>>> from selfcal.sim.paper import K_PAPER, POINTS_CAMERA_MM, REFERENCE_T_BASE_FLANGE, paper_world
>>> guesses = Guesses(K=K_PAPER, image_size=(1000, 1000), T_mount_camera=paper_world().T_flange_camera,
...                   points_camera=np.array(POINTS_CAMERA_MM), T_base_flange_reference=REFERENCE_T_BASE_FLANGE)
>>> plan = make_plan(guesses, Bounds(max_translation_mm=40, max_rotation_deg=30), ModelSpec(pixel_noise_px=1.0),
...                  Target.parse("rot=0.05deg,t=1mm", 800.0), stations=8)
>>> plan.names[:4]
['ref', 't1', 't2', 't3']
>>> bool(plan.design.std["translation"] < 10.0)
True
"""

from selfcal.planning.candidates import Bounds
from selfcal.planning.check import PlanCheck, check_poses
from selfcal.planning.guesses import Guesses
from selfcal.planning.information import DEFAULT_TARGET, Target
from selfcal.planning.planned import Plan, make_plan

__all__ = ["Bounds", "DEFAULT_TARGET", "Guesses", "Plan", "PlanCheck", "Target", "check_poses", "make_plan"]
