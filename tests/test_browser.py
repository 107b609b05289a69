"""End to end in headless Chromium: open ``/``, wait for the scene, label the live grid
through viser's GUI, then find the stored row through the API.

Uses Debian's ``/usr/bin/chromium`` through Playwright (never ``playwright install``).
Skips without it, except on CI (``CI=true``), where a missing browser is a failure.
Takes a screenshot once the scene is drawn: into ``docs/screenshot.png`` (the README's
picture) with ``PAVLOV_UPDATE_SCREENSHOT=1``, else into pytest's temporary directory, so a
test run leaves the checkout unchanged.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from server.inprocess import free_port, serve_in_thread

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--enable-unsafe-swiftshader",
]
DOCS_SCREENSHOT = Path(__file__).resolve().parent.parent / "docs" / "screenshot.png"
SCENE_TIMEOUT_MS = 90_000  # SwiftShader draws about one frame a second here
UI_TIMEOUT_MS = 60_000
"""The longest wait for the page to answer an action (a label chosen, a button's message, a
count of rows): a second or two normally. A bound, not an expectation: a run on a machine
slowed 2.5 times (session 16) failed once with the 10-30 s waits these replaced."""
SCENE_FPS = 2.0
"""The scene's frames a second in the browser tests (``Settings.scene_fps``; the simulation
keeps its default 10 Hz). At 10 frames a second the scene updates keep headless Chromium's
main thread busy here (SwiftShader, two cores): every Playwright action waits for it, and one
dropdown choice took 11-14 s against 1-3 s at 2 (the whole test 143 s against about 60 s)."""

pytestmark = [pytest.mark.browser, pytest.mark.slow]


def _require_chromium() -> None:
    if CHROMIUM.exists():
        return
    if os.environ.get("CI") == "true":
        pytest.fail(f"CI=true but {CHROMIUM} is missing: install Debian's chromium package")
    pytest.skip(f"{CHROMIUM} is missing")


@pytest.fixture
def app_url(tmp_path: Path) -> Iterator[str]:
    """The full app (database, live session, viser scene) under uvicorn on a free port."""
    _require_chromium()

    from server.app import create_app
    from server.settings import Settings

    port = free_port()
    settings = Settings(
        db_url=f"sqlite:///{tmp_path / 'pavlov.db'}", port=port, viser=True, scene_fps=SCENE_FPS
    )
    with serve_in_thread(create_app(settings), port) as url:
        yield url


def _wait_for_scene(frame, timeout_ms: int) -> None:
    """Until the scene tree holds the map and the robot and two more frames were drawn."""
    frame.wait_for_function(
        """() => {
            const tree = window.__viserSceneTree?.getState?.();
            return !!tree && ["/world/walls", "/world/robot", "/world/grid/occupancy"]
                .every((name) => name in tree);
        }""",
        timeout=timeout_ms,
    )
    drawn = frame.evaluate("() => window.__viserTestpoints?.rendererInfo?.render?.frame ?? 0")
    frame.wait_for_function(
        "(n) => (window.__viserTestpoints?.rendererInfo?.render?.frame ?? 0) >= n + 2",
        arg=drawn,
        timeout=timeout_ms,
    )


@contextlib.contextmanager
def chromium_page(tmp_path: Path, size: tuple[int, int] = (960, 600)) -> Iterator[Any]:
    """A page in Debian's Chromium (headless, fresh profile, ``size`` pixels), closed
    afterwards. SwiftShader's time per frame grows with the pixels, and every click waits
    for a frame: 960x600 is about half the time of the documentation's 1440x900."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        context = playwright.chromium.launch_persistent_context(
            str(tmp_path / "chromium-profile"),
            executable_path=str(CHROMIUM),
            headless=True,
            args=CHROMIUM_ARGS,
            viewport={"width": size[0], "height": size[1]},
        )
        # SwiftShader draws about a frame a second, slower while the app is busy: a click
        # waits for the page to take its input, which can take longer than Playwright's 30 s
        context.set_default_timeout(SCENE_TIMEOUT_MS)
        try:
            yield context.pages[0] if context.pages else context.new_page()
        finally:
            context.close()


def open_scene(page: Any, url: str, button: str) -> tuple[Any, Any]:
    """Open the app's page at ``url`` and wait until the scene shows ``button`` and is drawn.

    Returns:
        (the viser iframe's frame locator, its frame).
    """
    from playwright.sync_api import expect

    page.goto(f"{url}/")
    scene = page.frame_locator("#viser")
    expect(scene.get_by_role("button", name=button)).to_be_visible(timeout=SCENE_TIMEOUT_MS)
    viser_frame = page.frame(url=lambda u: "/viser/" in u)
    assert viser_frame is not None, "the viser iframe did not load"
    _wait_for_scene(viser_frame, SCENE_TIMEOUT_MS)
    return scene, viser_frame


def test_label_the_live_grid_in_the_browser(app_url: str, tmp_path: Path) -> None:
    from playwright.sync_api import expect

    chosen = {"front": "door", "left": "wall", "back": "opening", "right": "undefined"}
    update = os.environ.get("PAVLOV_UPDATE_SCREENSHOT") == "1"
    with chromium_page(tmp_path, (1440, 900) if update else (960, 600)) as page:
        scene, viser_frame = open_scene(page, app_url, "Capture")
        capture = scene.get_by_role("button", name="Capture")
        expect(page.locator("#health")).to_have_text("live", timeout=UI_TIMEOUT_MS)
        expect(page.locator("#f-front")).not_to_have_text("–", timeout=UI_TIMEOUT_MS)

        capture.click()
        expect(scene.get_by_text("Captured", exact=False).first).to_be_visible(
            timeout=UI_TIMEOUT_MS
        )
        for direction, feature in chosen.items():
            _choose(scene, direction.capitalize(), feature)
        save = scene.get_by_role("button", name="Save")
        expect(save).to_be_enabled(timeout=UI_TIMEOUT_MS)
        save.click()
        expect(scene.get_by_text("Saved grid #", exact=False)).to_be_visible(timeout=UI_TIMEOUT_MS)

        # For the picture: let the robot wander a while, with its trails and cones (the
        # documentation's picture 60 steps; a test run's 16).
        scene.get_by_text("Wander", exact=True).click()
        expect(page.locator("#mode")).to_have_text("wander", timeout=UI_TIMEOUT_MS)
        start = int(page.locator("#step").inner_text())
        page.wait_for_function(
            "(n) => Number(document.getElementById('step').textContent) >= n",
            arg=start + (60 if update else 16),
            timeout=90_000,
        )
        _dismiss_software_rendering_notice(scene)
        _wait_for_scene(viser_frame, SCENE_TIMEOUT_MS)
        shot = DOCS_SCREENSHOT if update else tmp_path / "screenshot.png"
        page.screenshot(path=str(shot))
        assert shot.stat().st_size > 10_000  # a drawn page, not an empty one

    page_of_grids = httpx.get(f"{app_url}/api/grids", params={"labelled": True}).json()
    assert page_of_grids["total"] == 1
    row = page_of_grids["items"][0]
    assert row["labels"] == chosen
    assert row["labeller"] == "human"


def _dismiss_software_rendering_notice(scene) -> None:
    """Close viser's "software WebGL" notice (SwiftShader here; a GPU shows none)."""
    notice = scene.locator(".mantine-Notification-root", has_text="Software WebGL")
    if notice.count():
        notice.first.locator("button").first.click()
        notice.first.wait_for(state="detached", timeout=UI_TIMEOUT_MS)


def _choose(scene, label: str, option: str) -> None:
    """Pick ``option`` in the viser dropdown labelled ``label`` (a Mantine select)."""
    dropdown = scene.get_by_role("textbox", name=label)
    if dropdown.count() == 0:
        dropdown = scene.get_by_label(label, exact=True)
    dropdown.click()
    scene.get_by_role("option", name=option, exact=True).click()
    expect_value = dropdown.input_value(timeout=UI_TIMEOUT_MS)
    assert expect_value == option, f"{label}: chose {option!r}, the dropdown shows {expect_value!r}"
