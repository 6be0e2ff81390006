"""Hierarchical QP solver (iHQP cascade) over dense QP back-ends (PIQP default, DAQP)."""

from cartesio_cli.solver.backends import Qp, QpBackend, QpResult, make_backend
from cartesio_cli.solver.hqp import HierarchicalQp, HqpResult, LevelProblem

__all__ = [
    "HierarchicalQp",
    "HqpResult",
    "LevelProblem",
    "Qp",
    "QpBackend",
    "QpResult",
    "make_backend",
]
