"""The linear methods: the paper's equations once (:mod:`.paper_equations`), method ``sun2017`` on them exactly
(:mod:`.sun2017`), and method ``linear`` without the paper's equal-depth assumption (:mod:`.general`)."""

from selfcal.solvers.linear.general import solve_linear
from selfcal.solvers.linear.sun2017 import solve_sun2017

__all__ = ["solve_linear", "solve_sun2017"]
