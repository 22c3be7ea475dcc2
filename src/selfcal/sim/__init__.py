"""Simulated worlds in absolute robot poses, the named scenes, truth files, and the image renderer
(only :mod:`selfcal.sim.render` imports OpenCV)."""
