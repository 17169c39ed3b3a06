"""The dashboard in a real headless Chromium: people rows appear and change; it recovers from a restart."""

from __future__ import annotations

import shutil

import pytest

from tests.conftest import free_port, wait_for, write_config

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="Debian's chromium is not installed (.ci/run installs it)")
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def _rows(page) -> list[str]:
    return page.eval_on_selector_all("#people tbody tr.person", "rows => rows.map(r => r.innerText)")


def test_dashboard_shows_live_people_and_recovers_after_a_restart(tmp_path, endpoint, spawn) -> None:
    from playwright.sync_api import sync_playwright

    cfg = write_config(tmp_path / "c.toml", endpoint, robot="dash1")
    run = spawn("run", "--config", str(cfg), name="run")
    port = free_port()
    dash = spawn("dash", "--connect", endpoint, "--robot", "dash1", "--port", str(port), name="dash")
    wait_for(lambda: f"http://127.0.0.1:{port}/" in dash.output(), 20, what="the dashboard to print its URL")
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        page = browser.new_page(viewport={"width": 1400, "height": 1000})
        page.goto(f"http://127.0.0.1:{port}/?robot=dash1")
        page.wait_for_selector("#people tbody tr.person", timeout=60_000)
        # the table is redrawn at the people rate, and a frame may hold nobody: read a full one
        first = wait_for(lambda: _rows(page), 10, what="a table with people in it")
        assert all("°C" in r or "–" in r for r in first), first
        wait_for(lambda: _rows(page) and _rows(page) != first, 10, what="people rows to change")
        wait_for(lambda: page.inner_text("#status") == "live", 10, what="the status badge to say live")
        wait_for(lambda: page.eval_on_selector_all("#health tbody tr", "r => r.length") >= 8, 10,
                 what="a health row per process")
        wait_for(lambda: page.eval_on_selector("#fused", "i => i.naturalWidth") == 640, 10, what="the fused image")
        page.screenshot(path=str(tmp_path / "dashboard.png"))
        assert (tmp_path / "dashboard.png").stat().st_size > 20_000

        run.stop()
        wait_for(lambda: "stale" in page.inner_text("#status"), 15, what="the page to say the data is stale")
        spawn("run", "--config", str(cfg), name="run-again")
        wait_for(lambda: page.inner_text("#status") == "live" and _rows(page), 60, what="the page to recover")
        page.screenshot(path=str(tmp_path / "dashboard-recovered.png"))
        browser.close()
