"""The feedback-module extension point and the YAML factory."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Protocol

from cartesio_cli.backends.base import RobotState
from cartesio_cli.errors import CartesioError, close_matches
from cartesio_cli.validation import quote

if TYPE_CHECKING:
    from cartesio_cli.interface.base import CartesianInterface


class FeedbackModule(Protocol):
    """Runs once per tick, after the robot is read and before the IK is solved."""

    name: str
    enabled: bool

    def update(self, ci: CartesianInterface, state: RobotState, dt: float) -> None:
        """Adjust the controller's references from the measured ``state``."""
        ...

    def set_enabled(self, enabled: bool) -> None:
        """Switch the module on or off (off: its corrections fade out)."""
        ...


def build_modules(
    entries: list[dict[str, Any]], ci: CartesianInterface, source: object = None
) -> list[FeedbackModule]:
    """Modules from the ``feedback:`` list of a stack: ``[{type: Stabilizer, ...}, ...]``."""
    from cartesio_cli.feedback.admittance import Admittance
    from cartesio_cli.feedback.stabilizer import Stabilizer

    kinds: dict[str, Any] = {"Stabilizer": Stabilizer, "Admittance": Admittance}
    modules: list[FeedbackModule] = []
    for i, entry in enumerate(entries):
        options = dict(entry)
        kind = options.pop("type", None)
        if kind not in kinds:
            raise CartesioError(
                f"feedback[{i}]: unknown module type {quote(kind)}",
                file=str(source) if source else None,
                key="feedback",
                suggestions=close_matches(str(kind), kinds),
            )
        try:
            modules.append(kinds[kind].from_options(ci, **options))
        except TypeError as exc:
            raise CartesioError(
                f"feedback[{i}] ({kind}): {exc}",
                file=str(source) if source else None,
                key="feedback",
            ) from None
    names = [m.name for m in modules]
    if len(set(names)) != len(names):
        raise CartesioError("feedback modules need distinct names", key="feedback")
    return modules
