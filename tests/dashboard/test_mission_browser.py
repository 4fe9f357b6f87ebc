"""`mrgs mission --dashboard` for real: robot processes over Zenoh, the page in Chromium."""

from __future__ import annotations

import os
import shutil
import signal
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from mrgs.dashboard import DashboardState, StatusFolderSource, serve
from mrgs.node.mission import Mission, MissionConfig

pytestmark = [pytest.mark.browser, pytest.mark.slow]

CHROMIUM = Path("/usr/bin/chromium")
ARTIFACTS = Path(os.environ.get("MRGS_ARTIFACTS", "artifacts"))
ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]


@pytest.fixture
def page() -> Iterator[Any]:
    if not CHROMIUM.exists():
        pytest.skip(f"Debian's chromium is not installed at {CHROMIUM} (apt-get install chromium)")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=ARGS)
        pg = browser.new_page(viewport={"width": 1600, "height": 1080})
        yield pg
        browser.close()


def cell(robot: str, field: str) -> str:
    return f'#team-table tr[data-robot="{robot}"] [data-field="{field}"]'


def test_live_mission_in_the_browser(page: Any, tmp_path: Path) -> None:
    mission = Mission(MissionConfig(out=tmp_path / "m", speed=2.0))
    state = DashboardState(mission.team)
    (tmp_path / "m").mkdir()
    source = StatusFolderSource([tmp_path / "m"], state, lost_after=4.0).start()
    errors: list[str] = []
    with serve(state, port=0, sources=[source]) as server:
        mission.start()
        try:
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.goto(server.url)
            page.wait_for_selector("#conn[data-state=open]", timeout=20000)
            for r in ("isr_small1", "isr_small2", "isr_small3"):
                page.wait_for_selector(cell(r, "liveness") + " .badge.alive", timeout=60000)
            assert page.locator("#team-table tbody tr").count() == 3
            before = int(page.get_attribute(cell("isr_small1", "bytes_sent"), "data-value")
                         or 0)
            page.wait_for_function(
                f"Number(document.querySelector('{cell('isr_small1', 'bytes_sent')}')"
                f".dataset.value) > {before}", timeout=30000)
            page.wait_for_function(
                "document.getElementById('map-canvas').dataset.markers === '3'",
                timeout=60000)
            page.wait_for_function(
                "document.getElementById('map-canvas').dataset.pending === '0'")
            drawn = page.evaluate("""() => {
              const c = document.getElementById('map-canvas');
              const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
              let white = 0;
              for (let i = 0; i < d.length; i += 4)
                if (d[i] > 245 && d[i + 1] > 245 && d[i + 2] > 245) white++;
              return white;
            }""")
            assert drawn > 1000
            mission.procs["isr_small3"].send_signal(signal.SIGKILL)
            page.wait_for_selector('#team-table tr[data-robot="isr_small3"]'
                                   '[data-liveness="lost"]', timeout=30000)
            assert page.inner_text(cell("isr_small3", "liveness")) == "lost"
            assert page.inner_text(cell("isr_small1", "liveness")) != "lost"
            shot = tmp_path / "mission_dashboard.png"
            page.screenshot(path=str(shot), full_page=True)
            ARTIFACTS.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(shot, ARTIFACTS / "mission_dashboard.png")
        finally:
            mission.stop()
    assert errors == []
