"""The ``--web`` page in a real headless Chromium: the robot renders, the page moves it.

Needs Debian's ``chromium`` (``apt-get install chromium chromium-driver``) and Playwright's
Python package, which drives that browser (no browser download). Skipped without them.
"""

from __future__ import annotations

import io
import os
import shutil
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest
from conftest import ROOT, robot

from cartesio_cli.session import Session
from cartesio_cli.viz import WebHandle, start_web

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
if not Path(CHROMIUM).exists():
    pytest.skip(
        "Debian chromium is not installed (apt-get install chromium chromium-driver)",
        allow_module_level=True,
    )
sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is not installed")
Image = pytest.importorskip("PIL.Image")

# As the machine's probe started Chromium (no network chatter, fresh profile), plus WebGL on
# the CPU through SwiftShader.
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--use-gl=angle",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
]
WIDTH, HEIGHT = 900, 650
SCREENSHOT_ENV = "CARTESIO_WEB_SCREENSHOT"


def wait_for(condition: Callable[[], bool], timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.05)
    return condition()


class PageEnv:
    """The controller, its page, and a browser tab on it."""

    def __init__(self, web: WebHandle, page: Any) -> None:
        self.web = web
        self.page = page
        assert web.runner is not None
        self.runner = web.runner

    def task(self, name: str) -> Any:
        latest = self.runner.latest
        assert latest is not None
        return latest.tasks[name]

    def project(self, point: np.ndarray) -> np.ndarray:
        """Pixel coordinates of a world point, from the browser's own camera."""
        camera = next(iter(self.web.server.get_clients().values())).camera
        w, x, y, z = camera.wxyz
        rotation = pin.Quaternion(w, x, y, z).matrix()
        p = rotation.T @ (np.asarray(point) - camera.position)  # camera looks along +z, y down
        f = (camera.image_height / 2) / np.tan(camera.fov / 2)
        return np.array([f * p[0] / p[2] + camera.image_width / 2,
                         f * p[1] / p[2] + camera.image_height / 2])  # fmt: skip


@pytest.fixture(scope="module")
def env() -> Iterator[PageEnv]:
    session = Session.build(ROOT / "stacks" / "panda.yaml")
    session.loop.schedule = None  # hold still: the page does the moving
    web = start_web(session, port=0)
    try:
        with sync_api.sync_playwright() as playwright:
            browser = playwright.chromium.launch(
                executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS
            )
            page = browser.new_page(viewport={"width": WIDTH, "height": HEIGHT})
            page.goto(web.url, wait_until="domcontentloaded")
            page.get_by_text("Connected").wait_for(timeout=60_000)
            page.get_by_text("EndEffector (Cartesian)").wait_for(timeout=30_000)
            assert wait_for(lambda: _camera_known(web), 30)
            yield PageEnv(web, page)
            browser.close()
    finally:
        web.close()
        assert session.loop.stats.statuses.keys() <= {"ok"}


def _camera_known(web: WebHandle) -> bool:
    clients = list(web.server.get_clients().values())
    try:
        return bool(clients) and clients[0].camera.image_height > 0
    except AssertionError:  # viser: no camera message from the browser yet
        return False


def _gray(png: bytes) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(png)).convert("L"), dtype=float)


def test_the_page_shows_the_robot(env: PageEnv, tmp_path: Path) -> None:
    # The 3-D view left of the panel, with the robot hidden, then shown: the meshes must
    # change a good part of it (the grid and the marker are there in both).
    view = {"x": 0, "y": 160, "width": 560, "height": 480}
    assert env.web.page is not None and env.web.page.view is not None
    robot_view = env.web.page.view
    robot_view.visible = False
    env.page.wait_for_timeout(1500)
    empty = _gray(env.page.screenshot(clip=view))
    robot_view.visible = True
    changed = [0.0]

    def robot_drawn() -> bool:
        shown = _gray(env.page.screenshot(clip=view))
        changed[0] = float((np.abs(shown - empty) > 40).mean())
        return changed[0] > 0.03

    drawn = wait_for(robot_drawn, 30)
    shot = Path(os.environ.get(SCREENSHOT_ENV) or tmp_path / "page.png")
    env.page.screenshot(path=str(shot))
    assert drawn, f"the robot changed only {changed[0]:.1%} of the view: see {shot}"
    assert float((empty < 250).mean()) > 0.01  # the empty scene is not blank either: the grid


def test_dragging_a_marker_moves_the_task_reference(env: PageEnv) -> None:
    marker = env.web.page.markers["EndEffector"] if env.web.page else None
    assert marker is not None
    before = env.task("EndEffector").reference.translation.copy()
    centre = np.array(marker.handle.position)
    wxyz = marker.handle.wxyz
    axis = pin.Quaternion(wxyz[0], wxyz[1], wxyz[2], wxyz[3]).matrix()[:, 0]  # marker's x
    scale = env.web.page.marker_scale
    start = env.project(centre + axis * scale * 0.7)
    end = env.project(centre + axis * scale * 1.2)
    mouse = env.page.mouse
    mouse.move(*start)
    mouse.down()
    for k in range(1, 11):
        mouse.move(*(start + (end - start) * k / 10))
        env.page.wait_for_timeout(40)
    mouse.up()

    def moved() -> bool:
        delta = env.task("EndEffector").reference.translation - before
        return float(np.dot(delta, axis)) > 0.03

    assert wait_for(moved, 10)
    delta = env.task("EndEffector").reference.translation - before
    assert np.linalg.norm(delta - axis * np.dot(delta, axis)) < 2e-3  # along that axis only
    assert wait_for(lambda: env.task("EndEffector").state == "online", 10)


def test_a_joint_slider_moves_the_postural_reference(env: PageEnv) -> None:
    before = env.task("Postural").posture_reference["panda_joint1"]
    label = env.page.locator("label", has_text="panda_joint1").first
    thumb = env.page.locator(f'[id="{label.get_attribute("for")}"]').get_by_role("slider")
    thumb.focus()
    for _ in range(5):
        thumb.press("ArrowRight")  # 5 steps of 0.01 rad
    assert wait_for(
        lambda: (
            env.task("Postural").posture_reference["panda_joint1"]
            == pytest.approx(before + 0.05, abs=1e-6)
        )
    )


def test_page_toggles_switch_activation_and_base_link(env: PageEnv) -> None:
    active = env.page.get_by_label("active").first
    active.click()
    assert wait_for(lambda: not env.task("EndEffector").active)
    active.click()
    assert wait_for(lambda: env.task("EndEffector").active)
    env.page.get_by_label("base link").click()
    env.page.get_by_role("option", name="panda_link1", exact=True).click()
    assert wait_for(lambda: env.task("EndEffector").base_link == "panda_link1"), (
        env.web.page.status.message,
        env.web.page.panels["EndEffector"].base.value,
    )
    # The marker stays on the robot's hand through the change (it follows the reference,
    # now fixed to panda_link1: wait for the posture's null-space motion to settle).
    assert wait_for(lambda: float(np.abs(env.runner.latest.v).max()) < 1e-5, 20)
    hand = env.task("EndEffector")
    model = robot("panda")
    model.update(env.runner.latest.q)
    world = model.frame_pose("panda_link1") * hand.reference
    assert wait_for(
        lambda: np.allclose(
            env.web.page.markers["EndEffector"].handle.position, world.translation, atol=1e-4
        )  # fmt: skip
    )


def test_an_obstacle_added_at_run_time_is_drawn_and_removed(env: PageEnv) -> None:
    client = env.web.client
    centre = np.array([0.45, -0.35, 0.25])  # beside the arm, in the initial view
    pixel = env.project(centre).astype(int)
    view = {"x": 0, "y": 0, "width": WIDTH, "height": HEIGHT}

    def redness() -> float:
        shot = np.asarray(Image.open(io.BytesIO(env.page.screenshot(clip=view))).convert("RGB"))
        x, y = int(np.clip(pixel[0], 3, WIDTH - 4)), int(np.clip(pixel[1], 3, HEIGHT - 4))
        r, g, b = shot[y - 3 : y + 4, x - 3 : x + 4].reshape(-1, 3).mean(axis=0)
        return float(r - max(g, b))

    before = redness()
    client.add_obstacle({"name": "ball", "type": "sphere", "radius": 0.08, "pose": [*centre]})
    try:
        assert wait_for(lambda: redness() > before + 30, 20), (before, redness())
    finally:
        client.remove_obstacle("ball")
    assert wait_for(lambda: abs(redness() - before) < 10, 20), (before, redness())
