"""Read a stack YAML file (CartesI/O's problem description) into a :class:`Problem`.

Validation here covers the file on its own (syntax, keys, types); names of links and joints
are checked against the robot when the controller builds the tasks.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from cartesio_cli.errors import CartesioError, close_matches
from cartesio_cli.stack.problem import MAX_DAMPING, Level, Problem, SolverOptions, TaskSpec
from cartesio_cli.stack.registry import Role
from cartesio_cli.stack.task_parser import finite_number, parse_task
from cartesio_cli.textfiles import read_text
from cartesio_cli.validation import quote, ros_token
from cartesio_cli.yamlfile import load_yaml

TOP_LEVEL_KEYS = {
    "stack", "constraints", "regularization", "solver_options", "robot", "targets", "scene",
    "feedback", "controller",
}  # fmt: skip
SUPPORTED_BACK_ENDS = ("piqp", "daqp")
#: Largest stack file (bytes): shipped stacks are ~5 kB.
MAX_STACK_BYTES = 256_000
SUPPORTED_FRONT_ENDS = ("ihqp",)


def load_problem(path: str | Path) -> Problem:
    """Parse and validate a stack file.

    Raises :class:`CartesioError` naming the file, line, task and key for anything wrong.
    """
    path = Path(path)
    data = load_yaml(read_text(path, "stack file", MAX_STACK_BYTES), path)
    return problem_from_dict(data, path)


def problem_from_dict(data: Any, path: Path | None = None) -> Problem:
    """Validate a parsed stack mapping (as read from YAML) into a :class:`Problem`."""
    if not isinstance(data, dict):
        raise CartesioError("a stack file must be a mapping with a 'stack' key", file=path)
    lines: dict[str, int] = getattr(data, "lines", {})

    def fail(message: str, key: str, **kw: Any) -> CartesioError:
        return CartesioError(message, file=path, line=lines.get(key), key=key, **kw)

    if "stack" not in data:
        raise fail(
            "missing the 'stack' key (a list of levels, each a list of task labels)", "stack"
        )
    warnings: list[str] = []
    specs: dict[str, TaskSpec] = {}

    def spec(label: Any, where: str) -> TaskSpec:
        if not isinstance(label, str):
            raise fail(f"expected a task label, got {quote(label)}", where)
        if label not in specs:
            if label not in data or label in TOP_LEVEL_KEYS:
                candidates = [k for k in data if k not in TOP_LEVEL_KEYS]
                raise fail(
                    f"task {quote(label)} is not defined (no top-level key {quote(label)})",
                    where,
                    suggestions=close_matches(label, candidates),
                )
            specs[label] = parse_task(label, data[label], path, warnings)
        return specs[label]

    levels_raw = data["stack"]
    if not isinstance(levels_raw, list) or not levels_raw:
        raise fail("expected a non-empty list of levels", "stack")
    levels: list[Level] = []
    for i, level in enumerate(levels_raw):
        if isinstance(level, str):
            level = [level]
        if not isinstance(level, list) or not level:
            raise fail(f"level {i} must be a non-empty list of task labels", "stack")
        tasks = [spec(label, "stack") for label in level]
        for t in tasks:
            if t.is_bound:
                raise t.error(f"{t.type} is a constraint: list it under 'constraints'", "type")
        levels.append(Level(tasks))
    _check_no_duplicates([t.label for lv in levels for t in lv.tasks], fail)

    constraints = [spec(c, "constraints") for c in _label_list(data, "constraints", fail)]
    regularization = [spec(r, "regularization") for r in _label_list(data, "regularization", fail)]
    stacked = {t.label for lv in levels for t in lv.tasks}
    for key, listed in (("constraints", constraints), ("regularization", regularization)):
        _check_no_duplicates([t.label for t in listed], lambda m, k=key: fail(m, k))
        for t in listed:
            if t.label in stacked:
                raise fail(f"task '{t.label}' is both in the stack and under '{key}'", key)
    used = set(specs)
    for t in list(specs.values()):
        parent_key = t.task_type.parent_key
        if parent_key is not None:
            parent = spec(t.params[parent_key], t.label)
            parent_type = parent.task_type
            if parent_type.role is not Role.TASK or parent_type.parent_key is not None:
                raise t.error(f"'{parent.label}' is a {parent.type}, not a task", parent_key)
    subtask_parents = [s for label, s in specs.items() if label not in used]
    _check_names(list(specs.values()))

    options = _parse_solver_options(data.get("solver_options"), fail, warnings)
    robot = data.get("robot")
    if robot is not None and not isinstance(robot, str):
        raise fail(f"expected a path to a robot file, got {quote(robot)}", "robot")
    targets = data.get("targets", {}) or {}
    if not isinstance(targets, dict):
        raise fail("expected a mapping task -> target", "targets")
    for label, target in targets.items():
        if label not in specs:
            raise fail(
                f"target for unknown task {quote(label)}",
                "targets",
                suggestions=close_matches(str(label), list(specs)),
            )
        if not isinstance(target, dict):
            raise fail(f"target of '{label}': expected a mapping, got {quote(target)}", "targets")
    scene = data.get("scene", []) or []
    if not isinstance(scene, list) or not all(isinstance(o, dict) for o in scene):
        raise fail("expected a list of objects (mappings with name, type, size, ...)", "scene")
    controller = data.get("controller")  # a registered name: checked when it is built
    if controller is not None and not (isinstance(controller, str) and controller.isidentifier()):
        raise fail(f"expected a controller's name, got {quote(controller)}", "controller")
    feedback = data.get("feedback", []) or []
    if not isinstance(feedback, list) or not all(isinstance(m, dict) for m in feedback):
        raise fail("expected a list of modules (mappings with a 'type')", "feedback")
    for key in data:
        if key not in TOP_LEVEL_KEYS and key not in specs and not _looks_like_task(data[key]):
            warnings.append(f"{path}: top-level key '{key}' is not used")
    return Problem(
        levels=levels,
        constraints=constraints,
        regularization_tasks=regularization,
        solver_options=options,
        robot=(path.parent / robot if path else Path(robot)) if robot else None,
        targets={str(k): dict(v) for k, v in targets.items()},
        scene=[dict(o) for o in scene],
        feedback=[dict(m) for m in feedback],
        controller=controller,
        source=path,
        warnings=warnings,
        subtask_parents=subtask_parents,
    )


def _looks_like_task(value: Any) -> bool:
    return isinstance(value, dict) and "type" in value


def _label_list(data: dict[str, Any], key: str, fail: Any) -> list[Any]:
    value = data.get(key) or []
    if not isinstance(value, list):
        raise fail("expected a list of task labels", key)
    return value


def _check_names(specs: list[TaskSpec]) -> None:
    """Every task's name is a valid ROS 2 name token and no two tasks share one."""
    owners: dict[str, str] = {}
    for t in specs:
        for label, what in ((t.label, "label"), (t.name, "name")):
            try:
                ros_token(label, f"a task {what}")
            except CartesioError as exc:
                raise t.error(exc.message, "name" if what == "name" else None) from None
        if t.name in owners and owners[t.name] != t.label:
            raise t.error(f"name '{t.name}' is also task '{owners[t.name]}''s name", "name")
        owners[t.name] = t.label
        if t.label in owners and owners[t.label] != t.label:
            raise t.error(f"label '{t.label}' is task '{owners[t.label]}''s name", "name")


def _check_no_duplicates(labels: list[str], fail: Any) -> None:
    seen: set[str] = set()
    for label in labels:
        if label in seen:
            raise fail(f"task '{label}' appears twice in the stack", "stack")
        seen.add(label)


def _parse_solver_options(raw: Any, fail: Any, warnings: list[str]) -> SolverOptions:
    options = SolverOptions()
    if raw is None:
        return options
    if not isinstance(raw, dict):
        raise fail("expected a mapping", "solver_options")
    for key, value in raw.items():
        if key == "regularization":
            options.regularization = finite_number(
                value, lambda m: fail(m, "solver_options"), minimum=0
            )
        elif key == "damping":
            options.damping = finite_number(value, lambda m: fail(m, "solver_options"), minimum=0)
            if options.damping > MAX_DAMPING:
                raise fail(
                    f"damping must be at most {MAX_DAMPING:g}, got {value!r}", "solver_options"
                )
        elif key == "tolerance":
            options.tolerance = finite_number(value, lambda m: fail(m, "solver_options"), minimum=0)
        elif key == "back_end":
            name = str(value).lower()
            if name in SUPPORTED_BACK_ENDS:
                options.back_end = name
            else:
                warnings.append(
                    f"solver_options.back_end '{value}' is not available: using 'piqp' "
                    f"(available: {', '.join(SUPPORTED_BACK_ENDS)})"
                )
        elif key == "front_end":
            if str(value).lower() not in SUPPORTED_FRONT_ENDS:
                warnings.append(
                    f"solver_options.front_end '{value}' is not available: using 'ihqp' "
                    "(a cascade of QPs, higher levels kept as equalities)"
                )
        else:
            warnings.append(f"solver_options.{key} is not used by cartesio")
    return options
