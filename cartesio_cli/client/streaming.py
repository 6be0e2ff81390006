"""Fast paths for references sent many times a second (jogs, drags, sliders).

A ROS 2 client's task proxies can *stream* references on topics (fire and forget) besides
calling services; a local client has only the calls. These pick the stream when there is
one, so a jog or a dragged marker does not wait for an answer per update.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any


def _prefer(proxy: Any, stream: str, call: str) -> Callable[..., Any]:
    method = getattr(proxy, stream, None)
    return method if callable(method) else getattr(proxy, call)


def velocity_sender(proxy: Any) -> Callable[..., Any]:
    """``send(twist)``: stream_velocity_reference, else set_velocity_reference."""
    return _prefer(proxy, "stream_velocity_reference", "set_velocity_reference")


def pose_sender(proxy: Any) -> Callable[..., Any]:
    """``send(pose)``: stream_pose_reference, else set_pose_reference."""
    return _prefer(proxy, "stream_pose_reference", "set_pose_reference")


def posture_sender(proxy: Any) -> Callable[..., Any]:
    """``send(posture)``: stream_reference_posture, else set_reference_posture."""
    return _prefer(proxy, "stream_reference_posture", "set_reference_posture")
