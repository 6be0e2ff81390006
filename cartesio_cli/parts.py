"""Optional parts of a session, attached by the commands that ask for them.

Each part has one lifecycle — :meth:`Session.attach` starts it (it hooks into the session,
typically as an observer of every tick), the session closes it when the run ends, and its
:meth:`~cartesio_cli.session.Part.summary` is its line of the run's report — so a command only
parses its options and attaches what was asked for::

    session.attach(WallClockPacing())
    session.attach(Video(Path("run.mp4")))
    session.attach(BagRecording(Path("bags/run")))     # cartesio_cli.record
    session.run(10.0)
    for line in session.summaries():
        print(line)
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cartesio_cli.errors import CartesioError
from cartesio_cli.runtime.pacing import WallClockPacer

if TYPE_CHECKING:
    from cartesio_cli.session import Session

DEFAULT_SIZE = (640, 480)  # pixels of videos and snapshots


def _renderer(session: Session, size: tuple[int, int]) -> Any:
    from cartesio_cli.backends.render import Renderer, RenderUnavailableError

    sim = session.simulation()
    try:
        return Renderer(sim.model, *size)
    except RenderUnavailableError as exc:
        raise CartesioError(f"cannot render offscreen: {exc}") from None


class WallClockPacing:
    """Run no faster than real time (``--realtime`` of an offline run)."""

    def __init__(self) -> None:
        self.pacer: WallClockPacer | None = None

    def attach(self, session: Session) -> None:
        pacer = self.pacer = WallClockPacer(session.loop.dt)
        session.observers.append(lambda loop: pacer.wait(loop.last_compute_time))

    def close(self) -> None:
        pass

    def summary(self) -> str | None:
        if self.pacer is None:
            return None
        return f"wall clock: {self.pacer.timing.describe()}; {self.pacer.late} ticks late"


class Video:
    """An MP4 of the simulation, a frame every tick it is due (offscreen: OSMesa or EGL)."""

    def __init__(self, path: Path, size: tuple[int, int] = DEFAULT_SIZE, fps: int = 30) -> None:
        self.path, self.size, self.fps = path, size, fps
        self._renderer: Any = None
        self._writer: Any = None

    def attach(self, session: Session) -> None:
        from cartesio_cli.backends.render import VideoWriter

        renderer = self._renderer = _renderer(session, self.size)
        sim = session.simulation()
        writer = self._writer = VideoWriter(self.path, fps=self.fps)

        def frame(_loop: object) -> None:
            writer.record(renderer, sim.data)

        session.observers.append(frame)

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
        if self._renderer is not None:
            self._renderer.close()
        self._writer = self._renderer = None

    def summary(self) -> str | None:
        return f"video: {self.path}"


class Snapshot:
    """A PNG of the simulation as it is when the run ends."""

    def __init__(self, path: Path, size: tuple[int, int] = DEFAULT_SIZE) -> None:
        self.path, self.size = path, size
        self._session: Session | None = None
        self._renderer: Any = None

    def attach(self, session: Session) -> None:
        self._renderer = _renderer(session, self.size)  # refused now, not at the end
        self._session = session

    def close(self) -> None:
        session, renderer = self._session, self._renderer
        self._session = self._renderer = None
        if session is None or renderer is None:
            return
        try:
            renderer.snapshot(session.simulation().data, self.path)
        finally:
            renderer.close()

    def summary(self) -> str | None:
        return f"snapshot: {self.path}"


class Viewer:
    """MuJoCo's passive viewer, synced every tick (needs a display)."""

    def __init__(self) -> None:
        self._viewer: Any = None

    def attach(self, session: Session) -> None:
        from cartesio_cli.backends.render import open_viewer

        sim = session.simulation()
        if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
            raise CartesioError("--viewer needs a display (DISPLAY is not set); try --video")
        viewer = self._viewer = open_viewer(sim.model, sim.data)
        session.observers.append(lambda _loop: viewer.sync())

    def close(self) -> None:
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None

    def summary(self) -> str | None:
        return None
