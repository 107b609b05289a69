"""End to end in headless Chromium: open ``/``, wait for the scene, create a task in the
Teach folder, click Reward, and see the value change through ``GET /api/views``; and the
teaching dashboard at ``/teach``.

Uses Debian's ``/usr/bin/chromium`` through Playwright (never ``playwright install``).
With ``PAVLOV_UPDATE_SCREENSHOT=1`` it also writes ``docs/teach.png`` and
``docs/dashboard.png`` (the README's pictures of the Teach folder and of the dashboard).
Skips without it, except on CI (``CI=true``), where a missing browser is a failure.
"""

from __future__ import annotations

import os
import re
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from server.inprocess import free_port, serve_in_thread
from tests.test_browser import (
    SCENE_FPS,
    UI_TIMEOUT_MS,
    _dismiss_software_rendering_notice,
    _require_chromium,
    _wait_for_scene,
    chromium_page,
    open_scene,
)

pytestmark = [pytest.mark.browser, pytest.mark.slow]

TASK = "Room A"
DOCS_SCREENSHOT = Path(__file__).resolve().parent.parent / "docs" / "teach.png"
DOCS_DASHBOARD = DOCS_SCREENSHOT.with_name("dashboard.png")


@pytest.fixture
def running_app(tmp_path: Path) -> Iterator[tuple[str, object]]:
    """The full app under uvicorn on a free port, and the app object (for its live session)."""
    _require_chromium()

    from server.app import create_app
    from server.settings import Settings

    port = free_port()
    db_url = f"sqlite:///{tmp_path / 'pavlov.db'}"
    settings = Settings(db_url=db_url, port=port, scene_fps=SCENE_FPS)
    app = create_app(settings)
    with serve_in_thread(app, port) as url:
        yield url, app


def test_reward_in_the_browser_changes_the_value(running_app, tmp_path: Path) -> None:
    from playwright.sync_api import expect

    url, app = running_app
    teaching = app.state.teaching
    # Test-only: stand the robot on stored view 0, so that a reward has an active field.
    pose = teaching.views().poses[0].copy()
    app.state.live.call(lambda s: setattr(s.sim, "true_pose", pose))

    update = os.environ.get("PAVLOV_UPDATE_SCREENSHOT") == "1"
    with chromium_page(tmp_path, (1440, 900) if update else (960, 600)) as page:
        scene, viser_frame = open_scene(page, url, "Create")
        create = scene.get_by_role("button", name="Create")

        # viser's text label points at another id than its input: find it by its row.
        label = scene.locator("label", has_text=re.compile(r"^New task$"))
        new_task = scene.locator(".mantine-Flex-root").filter(has=label).locator("input")
        new_task.first.fill(TASK)
        panel = app.state.scene.wait_teach()
        _wait_until(lambda: str(panel.new_task.value) == TASK)
        create.click()
        expect(scene.get_by_text(f"Created task {TASK}", exact=False)).to_be_visible(
            timeout=UI_TIMEOUT_MS
        )
        before = _value_of_view_0(url)
        assert abs(before) <= 1e-7

        scene.get_by_role("button", name="Reward").click()
        expect(scene.get_by_text("view(s) updated", exact=False)).to_be_visible(
            timeout=UI_TIMEOUT_MS
        )
        if update:  # closer to the map's middle, where the squares can be seen
            _dismiss_software_rendering_notice(scene)
            box = page.locator("#viser").bounding_box()
            page.mouse.move(box["x"] + box["width"] * 0.45, box["y"] + box["height"] * 0.6)
            for _ in range(3):
                page.mouse.wheel(0, -300)
                _wait_for_scene(viser_frame, 60_000)
            goal = scene.get_by_text(f"What {TASK} looks like", exact=False)
            goal.scroll_into_view_if_needed()
            _wait_for_scene(viser_frame, 60_000)
            page.screenshot(path=str(DOCS_SCREENSHOT))

    after = _value_of_view_0(url)
    assert after == pytest.approx(0.1 * before + 0.9 * 1.0, abs=1e-6)  # terminal TD step, r=1
    events = httpx.get(f"{url}/api/tasks/Room%20A/events").json()
    assert [e["kind"] for e in events] == ["reward"]


def _wait_until(condition, timeout_s: float = 30.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            pytest.fail("timed out waiting for the server to see the change")
        time.sleep(0.05)


def _value_of_view_0(url: str, task: str = TASK) -> float:
    body = httpx.get(f"{url}/api/views").json()
    return float(body["items"][0]["values"][task])


def test_the_teaching_dashboard_teaches_with_keys_and_refuses_a_bad_size(
    running_app, tmp_path: Path
) -> None:
    """``/teach``: the plan's squares, the signals table and the goal views follow the
    values; a key press rewards; a size the API refuses shows its reason and stores nothing;
    a taught task is not deleted, a typo is, and a rename keeps the signals."""
    from playwright.sync_api import expect

    url, app = running_app
    teaching = app.state.teaching
    pose = teaching.views().poses[0].copy()  # test-only: stand the robot on stored view 0
    app.state.live.call(lambda s: setattr(s.sim, "true_pose", pose))
    assert httpx.post(f"{url}/api/tasks", json={"name": "Lab"}).status_code == 201
    view_0 = int(teaching.views().ids[0])
    before = _value_of_view_0(url, "Lab")

    update = os.environ.get("PAVLOV_UPDATE_SCREENSHOT") == "1"
    with chromium_page(tmp_path, (1440, 900) if update else (960, 600)) as page:
        page.goto(f"{url}/teach")
        expect(page.locator("body")).to_have_attribute("data-ready", "true", timeout=60_000)
        expect(page.locator("#task")).to_have_value("Lab")
        squares = page.locator("#plan-views rect")
        expect(squares).to_have_count(len(teaching.views().ids))

        page.locator("body").press("r")  # the reward key
        expect(page.locator("#events tr")).to_have_count(1, timeout=UI_TIMEOUT_MS)
        expect(page.locator("#message")).to_contain_text("Rewarded Lab by 1")
        after = _value_of_view_0(url, "Lab")
        assert after == pytest.approx(0.1 * before + 0.9 * 1.0, abs=1e-6)
        square = page.locator(f'#plan-views rect[data-view="{view_0}"]')
        expect(square).to_have_attribute("data-value", re.compile(r"^0\.9"), timeout=UI_TIMEOUT_MS)
        red, green, _ = map(int, re.findall(r"\d+", square.get_attribute("fill")))
        assert green > red  # drawn green: the task values it
        goal = page.locator("#goals figure").first
        expect(goal).to_contain_text("value 0.9", timeout=UI_TIMEOUT_MS)
        width = goal.locator("img").evaluate("(img) => img.decode().then(() => img.naturalWidth)")
        assert width == 720  # the stored panorama itself

        square.click()  # the view's own panorama and values
        expect(page.locator("#picked-card")).to_be_visible()
        expect(page.locator("#picked-values")).to_contain_text("Lab 0.9")
        assert page.locator("#picked-img").get_attribute("src") == f"/api/views/{view_0}.png"

        page.fill("#size", "50")
        page.click("#punish")
        expect(page.locator("#message")).to_contain_text("less than or equal to 10")
        assert [e["kind"] for e in _events(url, "Lab")] == ["reward"]  # nothing stored
        assert _value_of_view_0(url, "Lab") == after

        page.click("#undo")
        expect(page.locator("#events tr")).to_have_count(2, timeout=UI_TIMEOUT_MS)
        expect(page.locator("#events tr").first).to_contain_text("undo #")
        expect(page.locator("#signals-hint")).to_have_text("2 in all, newest first")

        page.fill("#explore", "1.5")  # refused: nothing starts
        page.click("#start")
        expect(page.locator("#message")).to_contain_text("body.epsilon: Input should be less")
        expect(page.locator("#running")).to_have_text("not running")
        page.fill("#explore", "0.5")
        page.click("#start")  # the robot homes: its target is ringed on the plan
        expect(page.locator("#message")).to_contain_text(
            "Started Lab (explore 0.5): the robot is in teach mode"
        )
        expect(page.locator("#running")).to_have_text("the robot is learning Lab (explore 0.50)")
        expect(page.locator("#plan-views rect.target")).to_have_count(1, timeout=UI_TIMEOUT_MS)
        page.click("#stop")  # queued behind the next step, which may wait for a late scan
        expect(page.locator("#message")).to_contain_text(
            "Stopped Lab: the robot is in manual mode", timeout=UI_TIMEOUT_MS
        )
        expect(page.locator("#plan-views rect.target")).to_have_count(0, timeout=UI_TIMEOUT_MS)
        expect(page.locator("#plan-views rect.feasible")).to_have_count(0)

        page.click("#delete")  # a taught task stays: its signals are an append-only log
        expect(page.locator("#message")).to_contain_text("an append-only log")
        page.fill("#new-task", "Lba")  # a typo, deleted before it is taught
        page.click("#create")
        expect(page.locator("#task")).to_have_value("Lba")
        expect(page.locator("#events tr")).to_have_count(0, timeout=UI_TIMEOUT_MS)
        page.click("#delete")
        expect(page.locator("#message")).to_have_text("Deleted task Lba.")
        expect(page.locator("#task option")).to_have_text(["Lab"])
        if update:
            page.fill("#size", "2")
            page.locator("body").press("r")
            expect(page.locator("#events tr")).to_have_count(3, timeout=UI_TIMEOUT_MS)
            expect(square).to_have_attribute(
                "data-value", re.compile(r"^1\.8"), timeout=UI_TIMEOUT_MS
            )
            page.screenshot(path=str(DOCS_DASHBOARD))
            return

        page.fill("#new-task", "The Lab")
        page.click("#rename")
        expect(page.locator("#message")).to_contain_text("Renamed Lab to The Lab")
        expect(page.locator("#task option")).to_have_text(["The Lab"])
        expect(page.locator("#events tr")).to_have_count(2, timeout=UI_TIMEOUT_MS)
    assert [t["name"] for t in httpx.get(f"{url}/api/tasks").json()] == ["The Lab"]
    assert [e["kind"] for e in _events(url, "The Lab")] == ["reward", "undo"]
    assert _value_of_view_0(url, "The Lab") == pytest.approx(before, abs=1e-9)


def _events(url: str, task: str) -> list[dict]:
    return httpx.get(f"{url}/api/tasks/{task}/events").json()
