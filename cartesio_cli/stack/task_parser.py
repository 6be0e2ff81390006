"""One task definition (a stack's top-level mapping, or builder keywords) into a :class:`TaskSpec`.

The common keys (``name``, ``active``, ``lambda``, ``weight``, ``indices``...) are checked here;
the keys of each type by its :class:`~cartesio_cli.stack.registry.TaskType` record. Names of
links and joints are checked against the robot later, when the controller builds the task.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from cartesio_cli import validation as rules
from cartesio_cli.errors import close_matches
from cartesio_cli.stack.problem import TaskSpec, Weight
from cartesio_cli.stack.registry import find_task_type, type_names
from cartesio_cli.validation import LAMBDA_MAX, MAX_WEIGHT, quote

COMMON_KEYS = {
    "type", "name", "active", "lambda", "lambda2", "kp", "kd", "weight", "indices",
    "remove_indices", "disabled_joints", "enabled_joints", "lib_name",
}  # fmt: skip
#: Keys CartesI/O plugins use that cartesio accepts and ignores (with a warning).
KNOWN_FOREIGN_KEYS = {
    "is_body_jacobian", "use_local_subspace", "stiffness", "damping", "force_dead_zone",
    "inertia", "filter_damping", "use_inertia",
}  # fmt: skip
IGNORED_KEYS = ("use_inertia", "lib_name")
#: Largest ``lambda2`` (its derivative gain is ``lambda2 / dt``: at most 2/dt is stable).
LAMBDA2_MAX = 2.0
#: Largest explicit gains: ``kp`` [1/s²] and ``kd`` [1/s] (a 10 kHz loop's stable range).
KP_MAX, KD_MAX = 1e8, 2e4


def parse_task(
    label: str, raw: Any, path: Path | None = None, warnings: list[str] | None = None
) -> TaskSpec:
    """Validate one task definition: the mapping under ``label`` in a stack file.

    Raises :class:`CartesioError` naming the file, line, task and key; appends the notes on
    ignored keys to ``warnings``.
    """
    warnings = [] if warnings is None else warnings
    line = getattr(raw, "line", None)
    lines = dict(getattr(raw, "lines", {}))
    probe = TaskSpec(label=label, type="?", file=path, line=line, lines=lines)
    if not isinstance(raw, Mapping):
        raise probe.error(f"a task definition must be a mapping, got {quote(raw)}")
    if "type" not in raw:
        raise probe.error("missing required key", "type")
    kind = raw["type"]
    record = find_task_type(kind) if isinstance(kind, str) else None
    if record is None:
        hint = (
            f" (plugin library {quote(raw['lib_name'])} is not available)"
            if "lib_name" in raw
            else ""
        )
        raise probe.error(
            f"unknown task type {quote(kind)}{hint}",
            "type",
            suggestions=close_matches(str(kind), type_names()),
        )
    allowed = COMMON_KEYS | set(record.keys)
    for key in raw:
        if key in allowed:
            continue
        if key in KNOWN_FOREIGN_KEYS:
            warnings.append(f"{path}:{lines.get(key)}: task '{label}': '{key}' is ignored")
            continue
        raise probe.error(
            f"unknown key for a {kind} task", str(key),
            suggestions=close_matches(str(key), sorted(allowed)),
        )  # fmt: skip
    for key in IGNORED_KEYS:
        if key in raw:
            warnings.append(f"{path}:{lines.get(key)}: task '{label}': '{key}' is ignored")

    spec = TaskSpec(label=label, type=kind, file=path, line=line, lines=lines)
    spec.params = record.parse_keys(raw, spec.error)
    _parse_common(spec, raw, record.rows_are_joints)
    if record.check is not None:
        record.check(spec)
    return spec


def _parse_common(spec: TaskSpec, raw: Mapping[str, Any], rows_are_joints: bool) -> None:
    def check(key: str, ok: bool, expected: str) -> Any:
        if not ok:
            raise spec.error(f"expected {expected}, got {quote(raw[key])}", key)
        return raw[key]

    if "name" in raw:
        spec.name = str(check("name", isinstance(raw["name"], str) and bool(raw["name"]), "a name"))
    if "active" in raw:
        spec.active = check("active", isinstance(raw["active"], bool), "true or false")

    def gain(key: str, maximum: float, meaning: str) -> float:
        value = finite_number(raw[key], lambda m: spec.error(m, key), 0.0)
        if value > maximum:
            raise spec.error(
                f"expected a number in [0, {maximum:g}] ({meaning}), got {quote(raw[key])}", key
            )
        return value

    if "lambda" in raw:
        spec.lambda_ = gain(
            "lambda", LAMBDA_MAX, "the fraction of the error corrected per control period"
        )
    if "lambda2" in raw:  # the acceleration controller's derivative gain (CartesI/O's)
        spec.lambda2 = gain("lambda2", LAMBDA2_MAX, "the derivative gain times the control period")
    for explicit, scaled, maximum, unit in (
        ("kp", "lambda", KP_MAX, "1/s²"),
        ("kd", "lambda2", KD_MAX, "1/s"),
    ):
        if explicit in raw:
            if scaled in raw:
                raise spec.error(f"give '{scaled}' or '{explicit}', not both", explicit)
            setattr(
                spec,
                explicit,
                gain(explicit, maximum, f"the acceleration controller's gain [{unit}]"),
            )
    if "weight" in raw:
        spec.weight = _parse_weight(spec, raw["weight"], rows_are_joints)
    for key in ("indices", "remove_indices"):
        if key in raw:
            value = raw[key]
            ok = isinstance(value, list) and all(
                isinstance(i, int) and not isinstance(i, bool) for i in value
            )
            setattr(spec, key, list(check(key, ok, "a list of integers")))
    if "indices" in raw and "remove_indices" in raw:
        raise spec.error("'indices' and 'remove_indices' are mutually exclusive", "remove_indices")
    if rows_are_joints and spec.indices is not None:
        raise spec.error(f"a {spec.type} task takes no 'indices' (use disabled_joints)", "indices")
    for key in ("disabled_joints", "enabled_joints"):
        if key in raw:
            value = raw[key]
            ok = isinstance(value, list) and all(isinstance(j, str) for j in value)
            setattr(spec, key, list(check(key, ok, "a list of joint names")))
    if "disabled_joints" in raw and "enabled_joints" in raw:
        raise spec.error(
            "'disabled_joints' and 'enabled_joints' are mutually exclusive", "enabled_joints"
        )


def finite_number(value: Any, fail: Any, minimum: float | None = None) -> float:
    """``value`` as a float: a finite number (``>= minimum``), else ``fail(message)`` raised."""
    if not rules.is_real(value) or not math.isfinite(value):
        raise fail(f"expected a finite number, got {quote(value)}")
    if minimum is not None and value < minimum:
        raise fail(f"expected a number >= {minimum}, got {quote(value)}")
    return float(value)


def _parse_weight(spec: TaskSpec, value: Any, rows_are_joints: bool) -> Weight:
    def ok_number(x: Any) -> bool:
        return rules.is_real(x) and math.isfinite(x) and 0 <= x <= MAX_WEIGHT

    if ok_number(value):
        return float(value)
    if isinstance(value, list) and value and all(ok_number(x) for x in value):
        return [float(x) for x in value]
    if isinstance(value, dict) and all(ok_number(x) for x in value.values()):
        if not rows_are_joints:
            raise spec.error(
                "a joint -> weight map is only allowed for tasks on joints (Postural)", "weight"
            )
        return {str(k): float(v) for k, v in value.items()}
    raise spec.error(
        "expected a non-negative number, a list of them or (Postural) a joint map, "
        f"got {quote(value)}",
        "weight",
    )


def build_spec(type_name: str, label: str, **keys: Any) -> TaskSpec:
    """A spec written in Python, validated like a stack's: ``build_spec("Cartesian", "ee",
    distal_link="panda_hand_tcp", lambda_=0.1)`` (``lambda_`` for the YAML ``lambda``)."""
    raw = {"type": type_name, **{("lambda" if k == "lambda_" else k): v for k, v in keys.items()}}
    return parse_task(label, raw)
