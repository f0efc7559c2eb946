"""Solvers by name."""

from __future__ import annotations

from typing import Literal, get_args

from .base import Solver
from .dlt import DltSolver
from .opencv import OpenCvSolver

SolverName = Literal["dlt", "sqpnp", "iterative", "epnp", "ippe"]
SOLVER_NAMES: tuple[str, ...] = get_args(SolverName)


def make_solver(name: str) -> Solver:
    """A fresh solver instance for `name` (one of SOLVER_NAMES)."""
    if name == "dlt":
        return DltSolver()
    if name in SOLVER_NAMES:
        return OpenCvSolver(name)
    raise ValueError(f"unknown PnP solver {name!r}; known: {list(SOLVER_NAMES)}")
