"""No input can end a ROS thread: every callback answers a failure instead of raising.

An exception escaping a service, subscription or parameter callback ends rclpy's
``spin_once`` — and with it the executor thread serving every other endpoint. Each callback
is wrapped: a service answers ``success: false`` with a message naming what was wrong, a
subscription reports on ``/cartesian/errors``, a parameter set answers per parameter. Every
text sent back goes through :func:`~cartesio_cli.validation.safe_text`, so even an input
with a lone UTF-16 surrogate gets an answer that can be encoded.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

from rcl_interfaces.msg import SetParametersResult
from rclpy.parameter import Parameter
from rclpy.parameter_service import ParameterService

from cartesio_cli import validation as rules
from cartesio_cli.errors import CartesioError


def describe(exc: BaseException) -> str:
    """What went wrong, for a message: a user error's text, or the exception's type and text."""
    if isinstance(exc, CartesioError):
        return exc.format()
    return f"{type(exc).__name__}: {rules.quote(str(exc), 200)}"


def service(callback: Callable[[Any, Any], Any], report: Callable[[str], None]) -> Any:
    """A service callback that answers ``success: false`` rather than raise."""

    @functools.wraps(callback)
    def guarded(request: Any, response: Any) -> Any:
        try:
            answer = callback(request, response)
        except Exception as exc:
            message = f"the request was refused: {describe(exc)}"
            report(message)
            answer = response
            if hasattr(answer, "success"):
                answer.success = False
            if hasattr(answer, "message"):
                answer.message = message
        if hasattr(answer, "message"):
            answer.message = rules.safe_text(answer.message)
        return answer

    return guarded


def subscription(callback: Callable[[Any], None], report: Callable[[str], None]) -> Any:
    """A subscription callback that reports a bad message rather than raise."""

    @functools.wraps(callback)
    def guarded(message: Any) -> None:
        try:
            callback(message)
        except Exception as exc:
            report(f"a message was refused: {describe(exc)}")

    return guarded


class GuardedParameterService(ParameterService):
    """rclpy's parameter services, answering a malformed parameter instead of raising.

    rclpy's own set service raises on a parameter message it cannot convert (an unknown type
    code, an empty name), which ends the executor thread: here each parameter gets a result.
    """

    def _set_parameters_callback(self, request: Any, response: Any) -> Any:
        node = self._get_node()
        for message in request.parameters:
            response.results.append(_set_one(node, message))
        return response

    def _set_parameters_atomically_callback(self, request: Any, response: Any) -> Any:
        node = self._get_node()
        try:
            parameters = [_convert(message) for message in request.parameters]
            response.result = node.set_parameters_atomically(parameters)
        except Exception as exc:
            response.result = SetParametersResult(successful=False, reason=_reason(exc))
        return response

    def _describe_parameters_callback(self, request: Any, response: Any) -> Any:
        return _answering(super()._describe_parameters_callback, request, response)

    def _get_parameters_callback(self, request: Any, response: Any) -> Any:
        return _answering(super()._get_parameters_callback, request, response)

    def _get_parameter_types_callback(self, request: Any, response: Any) -> Any:
        return _answering(super()._get_parameter_types_callback, request, response)

    def _list_parameters_callback(self, request: Any, response: Any) -> Any:
        return _answering(super()._list_parameters_callback, request, response)


_TYPE_CODES = {t.value for t in Parameter.Type}


def _convert(message: Any) -> Parameter[Any]:
    rules.name(message.name, "a parameter name")
    code = message.value.type
    if code not in _TYPE_CODES:
        raise CartesioError(
            f"parameter {rules.quote(message.name)}: unknown value type code {rules.quote(code)}"
            f" (known: {', '.join(str(c) for c in sorted(_TYPE_CODES))})"
        )
    try:
        return Parameter.from_parameter_msg(message)
    except Exception:  # a value that does not match its type code
        raise CartesioError(
            f"parameter {rules.quote(message.name)}: its value does not match its type code "
            f"{rules.quote(code)}"
        ) from None


def _set_one(node: Any, message: Any) -> Any:
    try:
        return node.set_parameters_atomically([_convert(message)])
    except Exception as exc:
        return SetParametersResult(successful=False, reason=_reason(exc))


def _reason(exc: BaseException) -> str:
    """Why a parameter set failed, in terms of the input (not of rclpy's exceptions)."""
    from rclpy import exceptions as ros

    if isinstance(exc, CartesioError):
        text = exc.format()
    elif isinstance(exc, ros.ParameterNotDeclaredException):
        text = "no such parameter (this node has <task>.<property> ones: see list_parameters)"
    elif isinstance(exc, ros.InvalidParameterTypeException | ros.ParameterImmutableException):
        text = "a value of another type than the parameter's"
    elif isinstance(exc, ros.InvalidParameterValueException | ros.InvalidParameterException):
        text = "a value outside the parameter's range or rules"
    else:
        text = "the parameter could not be set"
    return rules.safe_text(text)


def _answering(callback: Callable[[Any, Any], Any], request: Any, response: Any) -> Any:
    try:
        return callback(request, response)
    except Exception:  # a query that rclpy cannot answer: an empty answer, not a dead thread
        return response
