"""The training dashboard at ``/training`` in headless Chromium: start a run, follow it to
its end, read its curves and its model's confusion matrix, promote the model; bad input
shows the API's reason and starts nothing.

Uses Debian's ``/usr/bin/chromium`` through Playwright, as ``tests/test_browser.py`` does
(a failure on CI when it is missing, a skip elsewhere). With ``PAVLOV_UPDATE_SCREENSHOT=1``
it writes ``docs/training.png``.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from core.labels import DIRECTIONS, FEATURES
from server.inprocess import free_port, serve_in_thread
from storage.db import transaction
from storage.repositories import add_grid_example
from tests.test_browser import UI_TIMEOUT_MS, _require_chromium, chromium_page
from tests.test_jobs_api import oracle_grids

pytestmark = [pytest.mark.browser, pytest.mark.slow]

DOCS_SCREENSHOT = Path(__file__).resolve().parent.parent / "docs" / "training.png"


@pytest.fixture
def training_app(tmp_path: Path) -> Iterator[tuple[str, object]]:
    """The app (no scene: the page does not need it) with 40 oracle-labelled grids stored."""
    _require_chromium()
    from server.app import create_app
    from server.settings import Settings

    port = free_port()
    app = create_app(Settings(db_url=f"sqlite:///{tmp_path / 'p.sqlite'}", port=port,
                              viser=False))  # fmt: skip
    with serve_in_thread(app, port) as url:
        grids, labels = oracle_grids()
        with transaction(app.state.sessions) as session:
            for grid, label in zip(grids, labels, strict=True):
                truth = {d: FEATURES[int(k)] for d, k in zip(DIRECTIONS, label, strict=True)}
                add_grid_example(
                    session=session, map_id=app.state.map_id, seed=11,
                    occupancy_logodds=grid, true_pose=(0.0, 0.0, 0.0),
                    odom_pose=(0.0, 0.0, 0.0), source="collect", oracle_labels=truth,
                    labels=truth, labeller="oracle",
                )  # fmt: skip
        yield url, app


def test_the_training_dashboard_runs_shows_and_promotes_a_detector(
    training_app, tmp_path: Path
) -> None:
    from playwright.sync_api import expect

    url, _ = training_app
    update = os.environ.get("PAVLOV_UPDATE_SCREENSHOT") == "1"
    with chromium_page(tmp_path, (1440, 900) if update else (960, 600)) as page:
        page.goto(f"{url}/training")
        expect(page.locator("body")).to_have_attribute("data-ready", "true", timeout=UI_TIMEOUT_MS)
        expect(page.locator("#runs tr[data-run]")).to_have_count(0)
        expect(page.locator("#runs td.empty")).to_contain_text("No run yet")
        expect(page.locator("#trainable")).to_have_text(
            "To train on: 40 labelled sonar grids · 0 labelled camera examples."
        )

        page.fill("#epochs", "0")  # refused by the API: its reason, and no run
        page.click("#start")
        expect(page.locator("#message")).to_contain_text(
            "422: body.config.epochs: Input should be greater than or equal to 1"
        )
        page.select_option("#kind", "trashcan")  # no camera examples stored
        expect(page.locator("#trainable")).to_contain_text(
            "A trashcan run needs at least 2: collect some first with `pavlov collect --kind camera"
        )
        page.fill("#epochs", "5")
        page.click("#start")
        expect(page.locator("#message")).to_contain_text("409: ")
        expect(page.locator("#message")).to_contain_text("the scene labels sonar grids only")
        assert httpx.get(f"{url}/api/jobs").json()["total"] == 0

        page.select_option("#kind", "features")
        page.click("#start")
        expect(page.locator("#message")).to_contain_text("Started run #1 (features, 40 examples)")
        row = page.locator('#runs tr[data-run="1"]')
        expect(row).to_contain_text("completed", timeout=60_000)
        run = httpx.get(f"{url}/api/jobs/1").json()
        assert run["status"] == "completed" and run["epochs_run"] >= 1
        expect(page.locator("#accuracy")).to_have_attribute("data-epochs", str(run["epochs_run"]))
        expect(page.locator("#accuracy polyline")).to_have_count(2)  # training and validation
        expect(page.locator("#run-status")).to_contain_text(f"{run['epochs_run']} epoch(s)")

        model = httpx.get(f"{url}/api/models").json()["items"][0]
        assert model["run_id"] == 1 and not model["live"]
        shown = f"Model #{model['id']}: validation accuracy {100 * model['val_accuracy']:.1f}%"
        expect(page.locator("#model h3")).to_have_text(shown, timeout=UI_TIMEOUT_MS)
        cells = page.locator("#model table.confusion td").all_inner_texts()
        assert [int(c) for c in cells] == [v for row in model["confusion"] for v in row]

        page.click("#promote")
        expect(page.locator("#message")).to_contain_text(
            f"Model #{model['id']} is now the live features detector"
        )
        expect(row).to_contain_text(re.compile(rf"#{model['id']} \(live\)"), timeout=UI_TIMEOUT_MS)
        expect(page.locator("#promote")).to_be_disabled()
        if update:
            page.screenshot(path=str(DOCS_SCREENSHOT))
    assert httpx.get(f"{url}/api/models/{model['id']}").json()["live"] is True


def test_a_running_run_is_followed_and_cancelled(training_app, tmp_path: Path) -> None:
    from playwright.sync_api import expect

    url, _ = training_app
    endless = {"epochs": 100_000, "patience": 0, "hidden": 8}  # runs until cancelled
    run = httpx.post(f"{url}/api/jobs", json={"kind": "features", "config": endless}).json()
    with chromium_page(tmp_path) as page:
        page.goto(f"{url}/training")
        row = page.locator(f'#runs tr[data-run="{run["id"]}"]')
        expect(row).to_contain_text("running", timeout=UI_TIMEOUT_MS)
        page.wait_for_function(  # the curves grow while it runs
            "() => Number(document.getElementById('accuracy').dataset.epochs ?? 0) >= 3",
            timeout=UI_TIMEOUT_MS,
        )
        expect(page.locator("#cancel")).to_be_enabled()
        page.click("#cancel")
        expect(page.locator("#message")).to_contain_text(f"Asked run #{run['id']} to stop.")
        expect(row).to_contain_text("cancelled", timeout=UI_TIMEOUT_MS)
        expect(page.locator("#cancel")).to_be_disabled()
    assert httpx.get(f"{url}/api/jobs/{run['id']}").json()["status"] == "cancelled"
