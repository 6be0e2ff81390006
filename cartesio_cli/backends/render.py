"""Offscreen rendering of a MuJoCo simulation: PNG snapshots, MP4 videos, the passive viewer.

The OpenGL platform is chosen once per process by :func:`select_gl_backend`: ``MUJOCO_GL``
if set (``osmesa``, ``egl``, ``glfw``, ...), else ``glfw`` when a display exists, else
``osmesa`` (software rendering; Debian package ``libosmesa6``). Importing this module before
:mod:`mujoco` also exports the choice as ``MUJOCO_GL``; the GL context class is picked
explicitly, so the choice holds even when :mod:`mujoco` was imported first.

Videos are H.264 MP4 files written through ``imageio-ffmpeg`` (its wheel bundles ffmpeg).
"""

from __future__ import annotations

import os


def select_gl_backend() -> str:
    """The OpenGL platform to render with (sets ``MUJOCO_GL`` to ``osmesa`` when headless)."""
    chosen = os.environ.get("MUJOCO_GL", "").strip().lower()
    if chosen and chosen not in ("enable", "enabled", "on", "true", "1"):
        return chosen
    if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        return "glfw"
    os.environ["MUJOCO_GL"] = "osmesa"
    return "osmesa"


GL_BACKEND = select_gl_backend()

# ruff: noqa: E402  (the GL platform must be chosen before MuJoCo's GL modules load)
import math
import weakref
from pathlib import Path
from typing import Any, Self

import mujoco
import numpy as np

__all__ = [
    "GL_BACKEND",
    "RenderUnavailableError",
    "Renderer",
    "VideoWriter",
    "open_viewer",
    "select_gl_backend",
]


class RenderUnavailableError(RuntimeError):
    """No OpenGL context can be created (no display, no OSMesa / EGL library)."""


def _gl_context(width: int, height: int) -> Any:
    """A current offscreen GL context of the platform :data:`GL_BACKEND`."""
    try:
        if GL_BACKEND == "osmesa":
            from mujoco.osmesa import GLContext
        elif GL_BACKEND == "egl":
            from mujoco.egl import GLContext
        else:
            from mujoco.glfw import GLContext
        context = GLContext(width, height)
        if getattr(context, "_context", True) in (None, 0):
            raise RuntimeError("context creation returned nothing")
        context.make_current()
    except Exception as exc:  # any failure of the GL stack means: no rendering here
        raise RenderUnavailableError(
            f"cannot create an OpenGL context with MUJOCO_GL={GL_BACKEND}: {exc}"
            " (headless: install libosmesa6 and use MUJOCO_GL=osmesa, or EGL with a GPU)"
        ) from exc
    return context


def _free_gl(gl: Any, context: Any) -> None:
    """Free a renderer's MuJoCo GL context, then its OpenGL context."""
    gl.make_current()
    context.free()
    gl.free()


def _tracking_camera(
    model: Any, body: int, distance: float | None, azimuth: float, elevation: float
) -> Any:
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_TRACKING
    camera.trackbodyid = body
    camera.distance = distance if distance is not None else 1.6 * float(model.stat.extent)
    camera.azimuth = azimuth
    camera.elevation = elevation
    return camera


def _fixed_camera(model: Any, camera: str | int) -> Any:
    cid = camera if isinstance(camera, int) else model.camera(camera).id
    if not 0 <= cid < model.ncam:
        raise ValueError(f"no camera {camera!r} in the model ({model.ncam} cameras)")
    fixed = mujoco.MjvCamera()
    fixed.type = mujoco.mjtCamera.mjCAMERA_FIXED
    fixed.fixedcamid = cid
    return fixed


class _Closable:
    """A resource released by :meth:`close`, also at the end of a ``with`` block."""

    def close(self) -> None:
        """Release the resource."""
        raise NotImplementedError

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class Renderer(_Closable):
    """Offscreen RGB renderer of a MuJoCo model.

    ``camera`` is ``None`` (default: a camera tracking body ``track_body``, the robot's root
    link, from ``distance``/``azimuth``/``elevation``), a model camera name or id, or a
    ready :class:`mujoco.MjvCamera`. The model's offscreen buffer is enlarged if needed.
    Raises :class:`RenderUnavailableError` when no GL context can be created.
    """

    def __init__(
        self,
        model: Any,
        width: int = 640,
        height: int = 480,
        camera: str | int | Any | None = None,
        track_body: int | str = 1,
        distance: float | None = None,
        azimuth: float = 135.0,
        elevation: float = -20.0,
    ) -> None:
        self.model = model
        self.width, self.height = width, height
        model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), width)
        model.vis.global_.offheight = max(int(model.vis.global_.offheight), height)
        self._gl = _gl_context(width, height)
        self._context = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._context)
        # GL objects must be freed with their own context current, and before interpreter
        # shutdown tears PyOpenGL down: a finalizer (not __del__) does both.
        self._release = weakref.finalize(self, _free_gl, self._gl, self._context)
        self.scene = mujoco.MjvScene(model, maxgeom=10000)
        self.option = mujoco.MjvOption()
        self._rect = mujoco.MjrRect(0, 0, width, height)
        self._rgb = np.zeros((height, width, 3), dtype=np.uint8)
        if camera is None:
            body = track_body if isinstance(track_body, int) else model.body(track_body).id
            self.camera = _tracking_camera(model, body, distance, azimuth, elevation)
        elif isinstance(camera, str | int):
            self.camera = _fixed_camera(model, camera)
        else:
            self.camera = camera

    def render(self, data: Any) -> np.ndarray:
        """The current frame of ``data`` as an ``(height, width, 3)`` uint8 RGB image."""
        if not self._release.alive:
            raise RuntimeError("renderer is closed")
        self._gl.make_current()
        mujoco.mjv_updateScene(
            self.model,
            data,
            self.option,
            None,
            self.camera,
            mujoco.mjtCatBit.mjCAT_ALL,
            self.scene,
        )
        mujoco.mjr_render(self._rect, self.scene, self._context)
        mujoco.mjr_readPixels(self._rgb, None, self._rect, self._context)
        return np.flipud(self._rgb).copy()

    def snapshot(self, data: Any, path_png: str | Path) -> np.ndarray:
        """Render ``data`` and save it as a PNG file; return the image."""
        import imageio.v3 as iio

        image = self.render(data)
        Path(path_png).parent.mkdir(parents=True, exist_ok=True)
        iio.imwrite(Path(path_png), image, extension=".png")
        return image

    def close(self) -> None:
        """Release the GL resources (the renderer cannot be used afterwards)."""
        self._release()


class VideoWriter(_Closable):
    """MP4 (H.264) writer that samples a running simulation at the video rate.

    Call :meth:`record` after every simulation step or control tick: it renders a frame each
    time the simulated time reaches the next frame time (``k / fps``), repeating the frame if
    the simulation jumped over several frame times, so that video time equals sim time.
    """

    def __init__(self, path: str | Path, fps: int = 30, quality: float = 7.0) -> None:
        self.path = Path(path)
        self.fps = fps
        self.quality = quality
        self.frames = 0
        self._writer: Any = None
        self._size: tuple[int, int] | None = None

    def due(self, sim_time: float) -> int:
        """How many frames are due at ``sim_time`` (0 when the next frame time is ahead)."""
        return max(0, math.floor(sim_time * self.fps + 1e-6) + 1 - self.frames)

    def record(self, renderer: Renderer, data: Any) -> int:
        """Render and write the frames due at ``data.time``; return how many were written."""
        count = self.due(float(data.time))
        if count:
            frame = renderer.render(data)
            for _ in range(count):
                self.add_frame(frame)
        return count

    def add_frame(self, frame: np.ndarray) -> None:
        """Append one ``(height, width, 3)`` uint8 RGB frame."""
        if self._writer is None:
            self._open(frame.shape[1], frame.shape[0])
        if (frame.shape[1], frame.shape[0]) != self._size:
            raise ValueError(f"frame size {frame.shape[1]}x{frame.shape[0]} != {self._size}")
        self._writer.send(np.ascontiguousarray(frame, dtype=np.uint8).tobytes())
        self.frames += 1

    def _open(self, width: int, height: int) -> None:
        import imageio_ffmpeg

        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._size = (width, height)
        self._writer = imageio_ffmpeg.write_frames(
            str(self.path),
            (width, height),
            fps=self.fps,
            codec="libx264",
            quality=self.quality,
            macro_block_size=2,  # H.264 with yuv420p only needs even sizes
            ffmpeg_log_level="error",
        )
        self._writer.send(None)  # start the generator

    def close(self) -> None:
        """Finish the file (no-op if no frame was written)."""
        if self._writer is not None:
            self._writer.close()
            self._writer = None


def open_viewer(model: Any, data: Any, **kwargs: Any) -> Any:
    """Open MuJoCo's interactive viewer on a running simulation (needs a display).

    Returns the :func:`mujoco.viewer.launch_passive` handle: call ``handle.sync()`` after
    each step and check ``handle.is_running()``. Keyword arguments are passed through.
    """
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise RenderUnavailableError("the interactive viewer needs a display (DISPLAY is not set)")
    import mujoco.viewer

    return mujoco.viewer.launch_passive(model, data, **kwargs)
