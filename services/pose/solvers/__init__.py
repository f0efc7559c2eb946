"""PnP solvers behind one interface: the seed's DLT and OpenCV's SQPNP, ITERATIVE, EPNP, IPPE.

    solver = make_solver("sqpnp")
    candidates = solver.solve(problem, prior)    # camera-frame poses, best first

`refine_lm` polishes a candidate with Levenberg-Marquardt; `RansacSolver` wraps any solver.
"""

from .base import CameraPose, PnPProblem, Solver, reprojection_residuals, reprojection_rmse
from .dlt import DltSolver
from .opencv import OpenCvSolver, refine_lm
from .ransac import RansacSolver
from .registry import SOLVER_NAMES, SolverName, make_solver

__all__ = [
    "CameraPose",
    "PnPProblem",
    "Solver",
    "reprojection_residuals",
    "reprojection_rmse",
    "DltSolver",
    "OpenCvSolver",
    "refine_lm",
    "RansacSolver",
    "SOLVER_NAMES",
    "SolverName",
    "make_solver",
]
