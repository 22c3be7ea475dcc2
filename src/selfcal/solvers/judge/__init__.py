"""The judgement of a calibration: the motion plan's refusals and warnings (:mod:`.plan`), the verdict
(:mod:`.verdict`) and the structure test of the residuals it reads (:mod:`.residual_structure`)."""
