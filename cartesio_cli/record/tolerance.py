"""What "the same run" means: a tolerance per physical quantity, with its reason.

On one machine a replay is bit-identical. Across CPUs the BLAS kernels (OpenBLAS picks them
per CPU: Prescott, Sandybridge, Haswell, SkylakeX...) round differently in the last bits;
those differences go through the hierarchy's null-space projections and come out as
~1e-9 rad in joint positions and ~1e-7 rad/s in velocities after a few seconds (measured on
the golden CENTAURO run). They are real numbers, not bugs, and they are millions of times
smaller than anything a robot can do. A tolerance is therefore a statement about physics:
what difference could not matter to a robot, and yet is far below any real regression (a
changed gain moves the joints by 1e-4 rad within ticks).

Each numeric field of a message is classified by its name into one :class:`Quantity`; the
first pattern that matches wins. ``cartesio diff --explain`` prints the table.
"""

from __future__ import annotations

import fnmatch
from dataclasses import dataclass, field

#: Joint and Cartesian positions, orientations and task errors: 0.1 µm / 0.1 µrad.
POSITION_TOLERANCE = 1e-7
#: Forces and torques: 100 µN.
FORCE_TOLERANCE = 1e-4
DEFAULT_DT = 1e-3


@dataclass(frozen=True)
class Quantity:
    """A kind of number in a recording, with the tolerance that makes two runs the same."""

    name: str
    unit: str
    tolerance: float
    meaning: str
    fields: tuple[str, ...]

    def matches(self, field_name: str) -> bool:
        """Whether a field (``pose.position.x``, ``velocity[3]``) is of this quantity."""
        bare = _bare(field_name)
        return any(fnmatch.fnmatchcase(bare, pattern) for pattern in self.fields)


def _bare(field_name: str) -> str:
    """``transforms[0].transform.translation.x`` -> ``transforms.transform.translation.x``."""
    out, depth = [], 0
    for char in field_name:
        if char == "[":
            depth += 1
        elif char == "]":
            depth -= 1
        elif depth == 0:
            out.append(char)
    return "".join(out)


def quantities(dt: float = DEFAULT_DT) -> list[Quantity]:
    """The quantities of a run at control period ``dt``, in matching order."""
    velocity = POSITION_TOLERANCE / dt
    return [
        Quantity(
            "exact",
            "-",
            0.0,
            "stamps and tick counters: control time is deterministic",
            ("*stamp*", "tick", "*.sec", "*.nanosec", "sec", "nanosec"),
        ),
        Quantity(
            "velocity",
            "m/s, rad/s",
            velocity,
            f"moves a position by its tolerance in one control period ({dt:g} s)",
            ("*velocity*", "*twist*", "v"),
        ),
        Quantity(
            "force",
            "N, N m",
            FORCE_TOLERANCE,
            "100x below a six-axis F/T sensor's resolution (~0.01 N)",
            ("*force*", "effort", "*wrench*", "*torque*"),
        ),
        Quantity(
            "setting",
            "-",
            1e-12,
            "gains and weights are commanded, not computed: equal but for float printing",
            ("gain", "task_lambda", "weight", "*lambda*"),
        ),
        Quantity(
            "position",
            "m, rad",
            POSITION_TOLERANCE,
            "100x below a joint encoder's resolution (~2e-5 rad) and 50x above the largest "
            "difference seen between BLAS kernels (2e-9 rad)",
            (
                "*position*",
                "*orientation*",
                "*translation*",
                "*rotation*",
                "error",
                "com*",
                "*reference*",
                "pose*",
                "base*",
                "q",
                "norm",
            ),
        ),
        Quantity("other", "?", 1e-9, "no physical unit known: compared almost exactly", ("*",)),
    ]


@dataclass
class Tolerances:
    """Per-quantity tolerances, optionally overridden for all numbers or per topic."""

    dt: float = DEFAULT_DT
    uniform: float | None = None  # --tol: one tolerance for every number
    per_topic: dict[str, float] = field(default_factory=dict)  # --topic-tol PATTERN=TOL
    per_quantity: dict[str, float] = field(default_factory=dict)  # --quantity-tol NAME=TOL
    _table: list[Quantity] = field(default_factory=list, init=False, repr=False)
    _cache: dict[str, tuple[str, float]] = field(default_factory=dict, init=False, repr=False)

    def __post_init__(self) -> None:
        self._table = quantities(self.dt)
        unknown = set(self.per_quantity) - {q.name for q in self._table}
        if unknown:
            names = ", ".join(q.name for q in self._table)
            raise ValueError(f"unknown quantity {sorted(unknown)} (known: {names})")

    @property
    def table(self) -> list[Quantity]:
        """The quantities in matching order."""
        return list(self._table)

    def topic_override(self, topic: str) -> float | None:
        """The tolerance set for a whole topic (``--topic-tol``), if any."""
        for pattern, value in self.per_topic.items():
            if fnmatch.fnmatchcase(topic, pattern):
                return value
        return self.uniform

    def of_field(self, field_name: str) -> tuple[str, float]:
        """(quantity name, tolerance) of one field."""
        cached = self._cache.get(field_name)
        if cached is None:
            quantity = next(q for q in self._table if q.matches(field_name))
            value = self.per_quantity.get(quantity.name, quantity.tolerance)
            cached = self._cache[field_name] = (quantity.name, value)
        return cached

    def explain(self) -> list[tuple[str, str, float, str, str]]:
        """Rows (quantity, unit, tolerance, field patterns, meaning) for ``--explain``."""
        rows = []
        for q in self._table:
            value = self.per_quantity.get(q.name, q.tolerance)
            if self.uniform is not None:
                value = self.uniform
            rows.append((q.name, q.unit, value, ", ".join(q.fields), q.meaning))
        return rows
