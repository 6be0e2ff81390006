"""The web page's safety layer: run-time obstacles and the close pairs' witness segments.

Fed the loop's safety report (``get_safety``, :mod:`cartesio_cli.runtime.safety`) a few
times a second; obstacles are redrawn only when they change, the segments every time.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

ROOT = "/safety"
OBSTACLE_RGB = (217, 64, 64)
PAIR_RGB = (255, 204, 0)
HELD_RGB = (255, 26, 26)
OPACITY = 0.45
PLANE_SIDE = 4.0  # m: a plane is drawn as a thin square this wide
PERIOD = 0.2  # s between reports


class SafetyView:
    """Draws one server's safety report; :attr:`status` holds its sentences."""

    def __init__(self, server: Any, client: Any) -> None:
        self.server = server
        self.client = client
        self.status: list[str] = []
        self._obstacles: list[dict[str, Any]] = []
        self._handles: list[Any] = []
        self._lines: Any = None
        self._next = 0.0

    def refresh(self) -> None:
        """Ask for a report when due and draw it."""
        now = time.monotonic()
        if now < self._next:
            return
        self._next = now + PERIOD
        self.show(self.client.get_safety())

    def show(self, report: dict[str, Any]) -> None:
        """Draw ``report``: obstacles if they changed, the pairs' segments always."""
        self.status = list(report.get("status", []))
        obstacles = list(report.get("obstacles", []))
        if obstacles != self._obstacles:
            for handle in self._handles:
                handle.remove()
            self._handles = [h for o in obstacles for h in self._draw(o)]
            self._obstacles = obstacles
        self._draw_pairs(report.get("pairs", []))

    def _draw(self, obstacle: dict[str, Any]) -> list[Any]:
        scene, kind = self.server.scene, obstacle["type"]
        name = f"{ROOT}/obstacles/{obstacle['name']}"
        x, y, z, *wxyz = obstacle["pose"]
        place = {"position": (x, y, z), "wxyz": tuple(wxyz)}
        look = {"color": OBSTACLE_RGB, "opacity": OPACITY}
        if kind == "box":
            return [scene.add_box(name, dimensions=tuple(obstacle["size"]), **look, **place)]
        if kind == "sphere":
            return [scene.add_icosphere(name, radius=obstacle["radius"], **look, **place)]
        if kind == "plane":
            size = (PLANE_SIDE, PLANE_SIDE, 0.002)
            return [scene.add_box(name, dimensions=size, **look, **place)]
        radius, length = obstacle["radius"], obstacle["length"]
        handles = [scene.add_cylinder(name, radius=radius, height=length, **look, **place)]
        if kind == "capsule":  # the cylinder and a sphere at each end, along local z
            frame = scene.add_frame(f"{name}_ends", show_axes=False, **place)
            handles.append(frame)
            for end, sign in (("top", 1.0), ("bottom", -1.0)):
                centre = (0.0, 0.0, sign * length / 2)
                sphere = scene.add_icosphere(
                    f"{name}_ends/{end}", radius=radius, position=centre, **look
                )
                handles.append(sphere)
        return handles

    def _draw_pairs(self, pairs: list[dict[str, Any]]) -> None:
        if not pairs:
            if self._lines is not None:
                self._lines.remove()
                self._lines = None
            return
        points = np.array([[p["point_a"], p["point_b"]] for p in pairs], dtype=np.float32)
        colours = np.array(
            [[HELD_RGB if p.get("held") else PAIR_RGB] * 2 for p in pairs], dtype=np.uint8
        )
        self._lines = self.server.scene.add_line_segments(
            f"{ROOT}/pairs", points=points, colors=colours, thickness=0.004
        )
