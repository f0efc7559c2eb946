"""Solvers by name (the names are the settings' `SolverName`)."""

from __future__ import annotations

from ..settings import SOLVER_NAMES, SolverName
from .base import Solver
from .dlt import DltSolver
from .opencv import OpenCvSolver

__all__ = ["SOLVER_NAMES", "SolverName", "make_solver"]


def make_solver(name: str) -> Solver:
    """A fresh solver instance for `name` (one of SOLVER_NAMES)."""
    if name == "dlt":
        return DltSolver()
    if name in SOLVER_NAMES:
        return OpenCvSolver(name)
    raise ValueError(f"unknown PnP solver {name!r}; known: {list(SOLVER_NAMES)}")
