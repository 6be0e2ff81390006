"""Read a stack YAML file (CartesI/O's problem description) into a :class:`Problem`.

Validation here covers the file on its own (syntax, keys, types); names of links and joints
are checked against the robot when the controller builds the tasks.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from cartesio_cli.errors import CartesioError, close_matches
from cartesio_cli.stack.problem import (
    CONSTRAINT_TYPES,
    TASK_TYPES,
    Level,
    Problem,
    SolverOptions,
    TaskSpec,
)
from cartesio_cli.textfiles import read_text
from cartesio_cli.validation import LAMBDA_MAX, MAX_WEIGHT, quote, ros_token
from cartesio_cli.yamlfile import load_yaml

COMMON_KEYS = {
    "type", "name", "active", "lambda", "lambda2", "weight", "indices", "remove_indices",
    "disabled_joints", "enabled_joints", "lib_name",
}  # fmt: skip
TYPE_KEYS: dict[str, set[str]] = {
    "Cartesian": {"distal_link", "base_link", "orientation_gain"},
    "Com": {"base_link"},
    "Postural": {"use_inertia"},
    "Gaze": {"distal_link", "base_link"},
    "Subtask": {"task"},
    "JointLimits": {"limits", "bound_scaling"},
    "VelocityLimits": {"limits", "bound_scaling"},
    # CENTAURO's add-on tasks (validated when built: see tasks/wheels.py)
    "WheelRolling": {"wheel_name", "wheel_radius", "contact_plane_normal", "include_z_axis"},
    "CentauroSteering": {
        "wheel_name", "max_steering_speed", "deadzone", "hysteresis", "hysteresis_comparator",
        "contact_plane_normal",
    },
}  # fmt: skip
REQUIRED_KEYS = {
    "Cartesian": {"distal_link"},
    "Gaze": {"distal_link"},
    "Subtask": {"task"},
    "WheelRolling": {"wheel_name", "wheel_radius"},
    "CentauroSteering": {"wheel_name"},
}
PARAM_TYPES = ("WheelRolling", "CentauroSteering")  # keep their own keys in TaskSpec.params
# Keys CartesI/O plugins use that we accept and ignore (with a warning).
KNOWN_FOREIGN_KEYS = {
    "is_body_jacobian", "use_local_subspace", "stiffness", "damping", "force_dead_zone",
    "inertia", "filter_damping", "use_inertia", "lambda2",
}  # fmt: skip
TOP_LEVEL_KEYS = {
    "stack", "constraints", "regularization", "solver_options", "robot", "targets", "scene",
    "feedback",
}  # fmt: skip
SUPPORTED_BACK_ENDS = ("piqp", "daqp")
#: Fastest joint velocity limit a stack may set (rad/s, m/s): a wheel at 100 rad/s is fast.
MAX_JOINT_VELOCITY = 1e3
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
            specs[label] = _parse_task(label, data[label], path, warnings)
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
            if t.is_constraint_type:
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
        if t.type == "Subtask":
            assert t.subtask_of is not None
            parent = spec(t.subtask_of, t.label)
            if parent.type not in TASK_TYPES or parent.type == "Subtask":
                raise t.error(f"'{t.subtask_of}' is a {parent.type}, not a task", "task")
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
            options.regularization = _number(value, lambda m: fail(m, "solver_options"), minimum=0)
        elif key == "tolerance":
            options.tolerance = _number(value, lambda m: fail(m, "solver_options"), minimum=0)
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


def _number(value: Any, fail: Any, minimum: float | None = None) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise fail(f"expected a finite number, got {quote(value)}")
    if minimum is not None and value < minimum:
        raise fail(f"expected a number >= {minimum}, got {quote(value)}")
    return float(value)


def _parse_task(label: str, raw: Any, path: Path | None, warnings: list[str]) -> TaskSpec:
    """Validate one task definition (types of the keys; names are checked later)."""
    line = getattr(raw, "line", None)
    lines = dict(getattr(raw, "lines", {}))
    probe = TaskSpec(label=label, type="?", file=path, line=line, lines=lines)
    if not isinstance(raw, dict):
        raise probe.error(f"a task definition must be a mapping, got {quote(raw)}")
    if "type" not in raw:
        raise probe.error("missing required key", "type")
    kind = raw["type"]
    all_types = TASK_TYPES + CONSTRAINT_TYPES
    if kind not in all_types:
        hint = (
            f" (plugin library '{raw['lib_name']}' is not available)" if "lib_name" in raw else ""
        )
        raise probe.error(
            f"unknown task type {quote(kind)}{hint}",
            "type",
            suggestions=close_matches(str(kind), all_types),
        )
    allowed = COMMON_KEYS | TYPE_KEYS[kind]
    for key in raw:
        if key in REQUIRED_KEYS.get(kind, set()) or key in allowed:
            continue
        if key in KNOWN_FOREIGN_KEYS:
            warnings.append(f"{path}:{lines.get(key)}: task '{label}': '{key}' is ignored")
            continue
        raise probe.error(
            f"unknown key for a {kind} task", str(key),
            suggestions=close_matches(str(key), sorted(allowed)),
        )  # fmt: skip
    for key in REQUIRED_KEYS.get(kind, set()):
        if key not in raw:
            raise probe.error(f"a {kind} task needs '{key}'", key)
    for key in ("lambda2", "use_inertia", "lib_name"):
        if key in raw:
            warnings.append(f"{path}:{lines.get(key)}: task '{label}': '{key}' is ignored")

    spec = TaskSpec(label=label, type=kind, file=path, line=line, lines=lines)

    def check(key: str, ok: bool, expected: str) -> Any:
        if not ok:
            raise spec.error(f"expected {expected}, got {quote(raw[key])}", key)
        return raw[key]

    def num(key: str, minimum: float | None = None) -> float:
        return _number(raw[key], lambda m: spec.error(m, key), minimum)

    if "name" in raw:
        spec.name = str(check("name", isinstance(raw["name"], str) and bool(raw["name"]), "a name"))
    if "active" in raw:
        spec.active = check("active", isinstance(raw["active"], bool), "true or false")
    if "lambda" in raw:
        spec.lambda_ = num("lambda", minimum=0.0)
        if spec.lambda_ > LAMBDA_MAX:
            raise spec.error(
                f"expected a number in [0, {LAMBDA_MAX:g}] (the fraction of the error corrected "
                f"per control period), got {quote(raw['lambda'])}",
                "lambda",
            )
    if "weight" in raw:
        spec.weight = _parse_weight(spec, raw["weight"])
    for key in ("indices", "remove_indices"):
        if key in raw:
            value = raw[key]
            ok = isinstance(value, list) and all(
                isinstance(i, int) and not isinstance(i, bool) for i in value
            )
            setattr(spec, key, list(check(key, ok, "a list of integers")))
    if "indices" in raw and "remove_indices" in raw:
        raise spec.error("'indices' and 'remove_indices' are mutually exclusive", "remove_indices")
    for key in ("disabled_joints", "enabled_joints"):
        if key in raw:
            value = raw[key]
            ok = isinstance(value, list) and all(isinstance(j, str) for j in value)
            setattr(spec, key, list(check(key, ok, "a list of joint names")))
    if "disabled_joints" in raw and "enabled_joints" in raw:
        raise spec.error(
            "'disabled_joints' and 'enabled_joints' are mutually exclusive", "enabled_joints"
        )
    for key in ("base_link", "distal_link"):
        if key in raw:
            setattr(spec, key, check(key, isinstance(raw[key], str), "a link name"))
    if kind == "Com" and spec.base_link != "world":
        raise spec.error("a Com task is expressed in 'world' only", "base_link")
    if "orientation_gain" in raw:
        spec.orientation_gain = num("orientation_gain", minimum=0.0)
    if "bound_scaling" in raw:
        spec.bound_scaling = num("bound_scaling", minimum=0.0)
        if spec.bound_scaling > 1.0:
            raise spec.error(
                f"expected a number in [0, 1], got {quote(raw['bound_scaling'])}", "bound_scaling"
            )
    if "limits" in raw:
        spec.limits = _parse_limits(spec, raw["limits"])
    if kind == "Subtask":
        spec.subtask_of = check("task", isinstance(raw["task"], str), "a task label")
        if spec.indices is None:
            raise spec.error("a Subtask needs 'indices'", "indices")
    if kind in PARAM_TYPES:
        spec.params = {k: raw[k] for k in TYPE_KEYS[kind] if k in raw}
    if kind == "Postural" and spec.indices is not None:
        raise spec.error("a Postural task takes no 'indices' (use disabled_joints)", "indices")
    return spec


def _parse_weight(spec: TaskSpec, value: Any) -> float | list[float] | dict[str, float]:
    def ok_number(x: Any) -> bool:
        return (
            isinstance(x, int | float)
            and not isinstance(x, bool)
            and math.isfinite(x)
            and 0 <= x <= MAX_WEIGHT
        )

    if ok_number(value):
        return float(value)
    if isinstance(value, list) and value and all(ok_number(x) for x in value):
        return [float(x) for x in value]
    if isinstance(value, dict) and all(ok_number(x) for x in value.values()):
        if spec.type != "Postural":
            raise spec.error("a joint -> weight map is only allowed for Postural tasks", "weight")
        return {str(k): float(v) for k, v in value.items()}
    raise spec.error(
        "expected a non-negative number, a list of them or (Postural) a joint map, "
        f"got {quote(value)}",
        "weight",
    )


def _parse_limits(spec: TaskSpec, value: Any) -> Any:
    def positive(x: Any) -> bool:
        real = isinstance(x, int | float) and not isinstance(x, bool)
        return real and math.isfinite(x) and 0 < x <= MAX_JOINT_VELOCITY

    def finite(x: Any) -> bool:
        return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)

    if spec.type == "VelocityLimits":
        if positive(value):
            return float(value)
        if isinstance(value, dict) and all(positive(v) for v in value.values()):
            return {str(k): float(v) for k, v in value.items()}
        raise spec.error(
            f"expected a finite positive number (rad/s or m/s, at most {MAX_JOINT_VELOCITY:g}) "
            f"or a joint -> limit map, got {quote(value)}",
            "limits",
        )
    if spec.type == "JointLimits":
        if isinstance(value, dict):
            out: dict[str, tuple[float, float]] = {}
            for joint, pair in value.items():
                if not (
                    isinstance(pair, list)
                    and len(pair) == 2
                    and all(finite(x) for x in pair)
                    and pair[0] <= pair[1]
                ):
                    raise spec.error(
                        f"joint '{joint}': expected [min, max] with min <= max, got {quote(pair)}",
                        "limits",
                    )
                out[str(joint)] = (float(pair[0]), float(pair[1]))
            return out
        raise spec.error(f"expected a joint -> [min, max] map, got {quote(value)}", "limits")
    raise spec.error(f"a {spec.type} task takes no 'limits'", "limits")
