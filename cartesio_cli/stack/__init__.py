"""Problem description: CartesI/O stack YAML -> validated :class:`Problem`."""

from cartesio_cli.stack.loader import load_problem, problem_from_dict
from cartesio_cli.stack.problem import Level, Problem, SolverOptions, TaskSpec

__all__ = ["Level", "Problem", "SolverOptions", "TaskSpec", "load_problem", "problem_from_dict"]
