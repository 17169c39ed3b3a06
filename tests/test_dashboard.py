"""The dashboard in a real headless Chromium: people rows appear and change; it recovers from a restart."""

from __future__ import annotations

import re
import shutil
import threading
import time

import numpy as np
import pytest

from schemas import People, SimTruth, decode
from service.detect.measurement.boxes import iou_matrix
from tests.conftest import free_port, session, wait_for, write_config

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="Debian's chromium is not installed (.ci/run installs it)")
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]


# a row's cells, each on its own: innerText runs them together ("2.20 m33.8 °C") while the
# table is being redrawn, which made a word-boundary match fail once
CELLS = "r => Array.from(r.cells, c => c.textContent.trim()).join(' | ')"


def _rows(page) -> list[str]:
    return page.eval_on_selector_all("#people tbody tr.person", f"rows => rows.map({CELLS})")


def _rows_by_id(page) -> dict[int, str]:
    pairs = page.eval_on_selector_all("#people tbody tr.person", f"rows => rows.map(r => [r.dataset.id, ({CELLS})(r)])")
    return {int(i): text for i, text in pairs}


class ThermalView:
    """Track ids of people the truth says the thermal camera sees, from our own subscription."""

    def __init__(self) -> None:
        self.people: dict[int, People] = {}
        self.truth: dict[int, SimTruth] = {}
        self.ids: set[int] = set()
        self.lock = threading.Lock()

    def on_people(self, smp) -> None:
        env = decode(smp.payload.to_bytes(), People)
        self._pair(env.header.stamp_ns, people=env.body)

    def on_truth(self, smp) -> None:
        env = decode(smp.payload.to_bytes(), SimTruth)
        self._pair(env.header.stamp_ns, truth=env.body)

    def _pair(self, stamp: int, people: People | None = None, truth: SimTruth | None = None) -> None:
        with self.lock:
            if people is not None:
                self.people[stamp] = people
            if truth is not None:
                self.truth[stamp] = truth
            p, t = self.people.get(stamp), self.truth.get(stamp)
            if p is None or t is None or not p.people:
                return
            seen = [g for g in t.people if g.visible and g.visible_fraction > 0.8 and "thermal" in g.boxes and "rgbd" in g.boxes]
            if seen:
                ov = iou_matrix(np.array([g.boxes["rgbd"] for g in seen]), np.array([d.bbox for d in p.people]))
                self.ids |= {p.people[j].id for j in range(len(p.people)) if ov[:, j].max() >= 0.5}


def test_dashboard_shows_live_people_and_recovers_after_a_restart(tmp_path, endpoint, spawn) -> None:
    from playwright.sync_api import sync_playwright

    cfg = write_config(tmp_path / "c.toml", endpoint, robot="dash1")
    port = free_port()
    dash = spawn("dash", "--connect", endpoint, "--robot", "dash1", "--port", str(port), name="dash")
    wait_for(lambda: f"http://127.0.0.1:{port}/" in dash.output(), 20, what="the dashboard to print its URL")
    view = ThermalView()
    with session(endpoint) as z, sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        page = browser.new_page(viewport={"width": 1400, "height": 1000})
        page.goto(f"http://127.0.0.1:{port}/?robot=dash1")
        # before the robot runs: each image panel says what it waits for, and no image is broken
        wait_for(lambda: "waiting for the first fused frame on fusewatch/dash1/fused/*" in page.inner_text("#fused-wait")
                 and "waiting for the first range-Doppler map on fusewatch/dash1/radar/range_doppler"
                 in page.inner_text("#rd-wait"), 10, what="the image panels to say what they wait for")
        assert page.eval_on_selector_all("img", "is => is.filter(i => !i.hidden && !(i.complete && i.naturalWidth))"
                                                ".map(i => i.id)") == []
        run = spawn("run", "--config", str(cfg), name="run")
        z.declare_subscriber("fusewatch/dash1/people", view.on_people)
        z.declare_subscriber("fusewatch/dash1/sim/truth", view.on_truth)
        page.wait_for_selector("#people tbody tr.person", timeout=60_000)
        # the table is redrawn at the people rate, and a frame may hold nobody: read a full one
        first = wait_for(lambda: _rows(page), 10, what="a table with people in it")

        def warm_rows() -> dict[int, str]:  # rows of people in the thermal camera's view
            with view.lock:
                return {i: r for i, r in _rows_by_id(page).items() if i in view.ids}

        rows = wait_for(warm_rows, 20, what="a row of someone the thermal camera sees")
        assert all(re.search(r"(^|\| )(2\d|3\d)\.\d °C( \||$)", r) for r in rows.values()), rows  # skin, in °C
        wait_for(lambda: _rows(page) and _rows(page) != first, 10, what="people rows to change")
        wait_for(lambda: page.inner_text("#status") == "live", 10, what="the status badge to say live")
        wait_for(lambda: page.eval_on_selector_all("#health tbody tr", "r => r.length") >= 8, 10,
                 what="a health row per process")
        wait_for(lambda: page.eval_on_selector("#fused", "i => i.naturalWidth") == 640, 10, what="the fused image")
        assert page.is_hidden("#fused-wait")
        wait_for(lambda: page.is_visible("#rd") and page.is_hidden("#rd-wait"), 10, what="the range-Doppler map")
        # the graph view: the robot's processes and keys from its q/config, each edge at its live rate
        expected = {("raw/rgbd/rgbd0", "fusion"), ("raw/thermal/thermal0", "fusion"), ("raw/radar/radar0", "radar"),
                    ("raw/laser/laser0", "detect"), ("fused/rgbd0", "detect"), ("radar/targets", "detect")}

        def edges() -> dict[tuple[str, str], float]:
            got = page.eval_on_selector_all("#graph .edge",
                                            "es => es.map(e => [e.dataset.key, e.dataset.reader, e.dataset.rate])")
            return {(k, r): float(rate) for k, r, rate in got if rate}

        # (the rates themselves depend on how busy the machine is: a loaded one read 2 Hz of RGB-D)
        wait_for(lambda: (lambda e: set(e) == expected and all(v > 0 for v in e.values()))(edges()), 20,
                 what="the graph view with every edge at a live rate")
        assert page.eval_on_selector_all("#graph .node rect.silent", "r => r.length") == 0  # every process heard
        page.screenshot(path=str(tmp_path / "dashboard.png"))
        assert (tmp_path / "dashboard.png").stat().st_size > 20_000

        run.stop()
        wait_for(lambda: "stale" in page.inner_text("#status"), 15, what="the page to say the data is stale")
        spawn("run", "--config", str(cfg), name="run-again")
        wait_for(lambda: page.inner_text("#status") == "live" and _rows(page), 60, what="the page to recover")
        page.screenshot(path=str(tmp_path / "dashboard-recovered.png"))
        browser.close()


def test_served_off_loopback_the_dashboard_asks_for_its_token(tmp_path, endpoint, spawn) -> None:
    """On 0.0.0.0 (any interface) every request needs the token printed in the address; the page
    sets a cookie so its own requests (events, images) carry it."""
    import urllib.error
    import urllib.request

    port = free_port()
    dash = spawn("dash", "--connect", endpoint, "--host", "0.0.0.0", "--port", str(port), name="dash",
                 env={"FUSEWATCH_DASH_TOKEN": ""})
    printed = wait_for(lambda: re.search(r"dashboard: (http://\S+\?token=(\S+))", dash.output()), 30,
                       what="the dashboard's address with its token")
    token = printed.group(2)  # type: ignore[union-attr]
    base = f"http://127.0.0.1:{port}"

    def get(path: str, headers: dict[str, str] | None = None) -> tuple[int, dict[str, str], bytes]:
        req = urllib.request.Request(base + path, headers=headers or {})
        try:
            with urllib.request.urlopen(req, timeout=5) as r:
                return r.status, dict(r.headers), r.read(200)
        except urllib.error.HTTPError as e:
            return e.code, dict(e.headers), e.read()

    for path in ("/", "/api/state", "/fused.jpg", "/?token=wrong"):
        code, _, body = get(path)
        assert code == 401 and b"token" in body, path
    code, headers, body = get(f"/?token={token}")
    assert code == 200 and b"<html" in body.lower() and f"fusewatch_token={token}" in headers["Set-Cookie"]
    assert get("/api/state", {"Cookie": f"fusewatch_token={token}"})[0] == 200
    assert get("/api/state", {"Authorization": f"Bearer {token}"})[0] == 200
    assert get("/api/state", {"Cookie": "fusewatch_token=guess"})[0] == 401
    # the pages' shared style holds nothing of the robot's: served to anyone (the fleet page too needs it)
    code, headers, body = get("/common.css")
    assert code == 200 and headers["Content-Type"].startswith("text/css") and b"body {" in body


def test_dashboard_shows_the_terrain_panel_of_the_omni_rig(tmp_path, endpoint, spawn) -> None:
    """The omni-terrain rig (people detection off: it needs a model): the terrain panel appears with
    the vegetation share, the mask image, and one cell per bearing sector."""
    from playwright.sync_api import sync_playwright

    from tests.test_rigs import rig

    cfg = rig("omni-terrain", endpoint, tmp_path, "dashomni",
              {'[workers.detect]              # YOLOX-like models on tiles around the panorama: --model M.onnx':
               "[workers.detect]\nenabled = false"})
    spawn("run", "--config", str(cfg), name="run")
    port = free_port()
    dash = spawn("dash", "--connect", endpoint, "--robot", "dashomni", "--port", str(port), name="dash")
    wait_for(lambda: f"http://127.0.0.1:{port}/" in dash.output(), 20, what="the dashboard to print its URL")
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        page = browser.new_page(viewport={"width": 1400, "height": 1200})
        page.goto(f"http://127.0.0.1:{port}/?robot=dashomni")
        page.wait_for_selector("#terrain-panel:not([hidden])", timeout=60_000)
        info = page.inner_text("#terrain-info")
        share = float(re.search(r"vegetation ([0-9.]+) %", info).group(1))  # type: ignore[union-attr]
        index = float(re.search(r"index alone ([0-9.]+) %", info).group(1))  # type: ignore[union-attr]
        assert 5 < share < index < 60, info
        assert page.eval_on_selector_all("#sectors .sector", "s => s.length") == 12
        page.wait_for_function("document.getElementById('terrain').naturalWidth === 1760", timeout=10_000)
        browser.close()


def test_the_fleet_view_shows_every_robot_and_one_row_a_person_and_its_history(tmp_path, spawn) -> None:
    """`fusewatch dash --fleet` on `fusewatch fleet`: two robots that see one person give one row
    with both robots in it, the zone's count, the robots' status; the slider shows stored sightings."""
    from playwright.sync_api import sync_playwright

    from schemas import Header, RobotPose, encode
    from service.bus import free_endpoint
    from tests.conftest import listening
    from tests.test_fleet_view import FLEET_TOML, StandIn

    router = free_endpoint()
    spawn("router", "--listen", router, name="router")
    listening(router)
    cfg = tmp_path / "fleet.toml"
    cfg.write_text(FLEET_TOML.format(db=tmp_path / "fleet.db"))
    spawn("fleet", "--config", str(cfg), "--connect", router, name="fleet")
    port = free_port()
    dash = spawn("dash", "--fleet", "--connect", router, "--port", str(port), name="dash")
    wait_for(lambda: f"http://127.0.0.1:{port}/fleet" in dash.output(), 20, what="the dashboard to print the fleet's URL")
    stop = threading.Event()
    with session(router) as z, sync_playwright() as pw:
        alpha, bravo = StandIn(z, "alpha"), StandIn(z, "bravo")

        def robots() -> None:
            while not stop.wait(0.05):
                alpha.publish([(3, 1.5, 2.0, 36.4)])
                bravo.publish([(8, 1.55, 2.05, None), (9, 6.0, 6.0, 35.0)])
                z.put("fusewatch/alpha/pose", encode(RobotPose(x_m=0.0, y_m=0.0, yaw_rad=0.5), Header(robot="alpha")))

        threading.Thread(target=robots, daemon=True).start()
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        page = browser.new_page(viewport={"width": 1400, "height": 900})
        page.goto(f"http://127.0.0.1:{port}/fleet")
        try:
            wait_for(lambda: page.eval_on_selector_all("#people tbody tr.person", "r => r.length") == 2, 30,
                     what="two fleet people from three tracks")
            rows = page.eval_on_selector_all("#people tbody tr.person", f"rows => rows.map({CELLS})")
            assert any("alpha #3" in r and "bravo #8" in r and "36.4 °C" in r and "aisle" in r for r in rows), rows
            robots_rows = page.eval_on_selector_all("#robots tbody tr.robot", f"rows => rows.map({CELLS})")
            assert [r.split(" | ")[:2] for r in robots_rows] == [["alpha", "live"], ["bravo", "live"]], robots_rows
            assert "0.0, 0.0" in robots_rows[0]  # alpha's pose
            wait_for(lambda: page.eval_on_selector_all("#zones tbody tr.zone", f"rows => rows.map({CELLS})") == ["aisle | 1"],
                     10, what="the zone's count")
            time.sleep(2.0)  # a second of sightings stored
            page.eval_on_selector("#time", "e => { e.value = -1; e.dispatchEvent(new Event('input')); }")
            said = wait_for(lambda: re.search(r"(\d+) sightings", page.inner_text("#when")), 10, what="the history")
            assert int(said.group(1)) > 10  # type: ignore[union-attr]
            page.screenshot(path=str(tmp_path / "fleet.png"))
            assert (tmp_path / "fleet.png").stat().st_size > 10_000
        finally:
            stop.set()
            browser.close()
