"""The page in a real browser (Debian chromium driven by Playwright) against a real run."""

from __future__ import annotations

import io
import shutil
import time
from urllib.parse import urlsplit

import numpy as np
import pytest

pytestmark = pytest.mark.browser

sync_api = pytest.importorskip("playwright.sync_api")

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run"]
LOCAL_HOSTS = {"127.0.0.1", "localhost"}


@pytest.fixture(scope="module")
def browser():
    if not shutil.which(CHROMIUM):
        pytest.skip(f"{CHROMIUM} is not installed (apt-get install chromium)")
    with sync_api.sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        yield b
        b.close()


class Page:
    """A page on the live view, recording console messages, page errors and every request."""

    def __init__(self, browser, url: str) -> None:
        self.context = browser.new_context(viewport={"width": 1400, "height": 860}, service_workers="block")
        self.requests: list[str] = []
        self.console: list[tuple[str, str]] = []
        self.errors: list[str] = []

        def route(r):
            self.requests.append(r.request.url)
            if urlsplit(r.request.url).hostname in LOCAL_HOSTS:
                r.continue_()
            else:
                r.abort()

        self.context.route("**/*", route)
        self.page = p = self.context.new_page()
        p.on("console", lambda m: self.console.append((m.type, m.text)))
        p.on("pageerror", lambda e: self.errors.append(str(e)))
        p.on("requestfailed", lambda r: self.errors.append(f"request failed: {r.url}"))
        p.on("websocket", lambda ws: self.requests.append(ws.url))
        p.goto(url)
        self.wait("() => window.worminator && worminator.frames > 3")

    def wait(self, predicate: str, arg=None, timeout_s: float = 15.0):
        # a function predicate: the page's CSP forbids eval of a string expression
        return self.page.wait_for_function(predicate, arg=arg, timeout=timeout_s * 1000)

    def js(self, expr: str, arg=None):
        return self.page.evaluate(expr, arg)

    def check_clean(self) -> None:
        bad = [(t, m) for t, m in self.console if t in ("error", "warning")]
        assert not bad, bad
        assert not self.errors, self.errors
        assert self.requests
        for url in self.requests:
            assert urlsplit(url).hostname in LOCAL_HOSTS, url

    def close(self) -> None:
        self.context.close()


@pytest.fixture
def open_page(browser):
    pages = []

    def make(srv) -> Page:
        pg = Page(browser, srv.url)
        pages.append(pg)
        return pg

    yield make
    for pg in pages:
        pg.close()


def _pixels(png: bytes) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)


def _near(img: np.ndarray, rgb, tol: int = 40) -> int:
    return int((np.abs(img - np.array(rgb)).sum(axis=2) < tol).sum())


def test_page_streams_and_draws_the_figure(make_server, open_page, tmp_path):
    srv = make_server(speed=5.0)
    pg = open_page(srv)
    view = pg.page.locator("#view canvas")
    pg.wait("() => worminator.frame && worminator.frame.tick > 5")
    a = view.screenshot()
    n0 = pg.js("() => worminator.frames")
    time.sleep(1.0)
    b = view.screenshot()
    assert pg.js("() => worminator.frames") - n0 > 10
    assert a != b  # the canvas moves with the run
    (tmp_path / "view.png").write_bytes(b)
    img = _pixels(b)
    w = img.shape[1]
    left, right = img[:, : w // 2], img[:, w // 2:]
    assert _near(left, (227, 65, 58)) > 200  # red motor neurons and muscles
    assert _near(left, (208, 212, 217)) > 100  # the other cells
    assert _near(left, (173, 224, 255), tol=90) > 50  # pale-blue highlights of depolarisation
    assert _near(right, (0, 229, 255)) > 10  # the cyan worm
    assert _near(right, (169, 176, 184)) > 300  # the arena's ring wall
    h = pg.js("() => worminator.hello")
    assert h["n_robots"] == 1 and len(h["cells"]) == 397
    pg.check_clean()


def test_clicking_a_neuron_stimulates_it(make_server, open_page, client_for):
    srv = make_server(speed=2.0)
    pg = open_page(srv)
    watcher = client_for(srv)
    idx = watcher.hello["cells"].index("AVM")
    pg.page.click("#pause")
    pg.wait("() => worminator.status.paused && worminator.frame.flags % 2 === 1")
    xy = pg.js("() => worminator.cellClientXY('AVM')")
    # hover names the cell
    pg.page.mouse.move(xy["x"], xy["y"])
    tip = pg.page.locator("#tooltip")
    tip.wait_for(state="visible")
    assert "AVM" in tip.inner_text() and "activity" in tip.inner_text()
    pg.page.mouse.click(xy["x"], xy["y"])
    pg.wait("() => document.getElementById('message').textContent.includes('AVM')")
    # the electrode fires it at the robot's next brain tick: step until then
    for _ in range(30):
        pg.page.click("#step")
        time.sleep(0.15)
        if pg.js("() => worminator.lastFiredTick('AVM')") >= 0:
            break
    tick = pg.js("() => worminator.lastFiredTick('AVM')")
    assert tick >= 1
    # another viewer's stream shows the same spike, at the same tick
    f = watcher.frames_until(lambda f: f.fired[idx] == 1)
    assert f.tick == tick
    pg.check_clean()


def test_toggling_an_ablation_changes_the_network(make_server, open_page, client_for):
    srv = make_server(speed=5.0)
    pg = open_page(srv)
    box = pg.page.locator("input[data-group='table1-gaba']")
    assert pg.page.locator("label.table1").count() == 3
    box.check()
    pg.wait("() => worminator.status.removed.length === 26")
    assert srv.server.driver.loop.network.removed.sum() == 26
    other = client_for(srv)
    gaba = other.hello["groups"]["table1-gaba"]
    assert other.hello["removed"] == sorted(gaba)
    f = other.frames_until(lambda f: f.tick > 0)
    assert np.all(f.activity[gaba] == 0)
    # the page's controls follow the run: another viewer's ablation ticks its box
    other.request(type="ablate", target="table1-dopamine", on=True)
    pg.wait("() => document.querySelector(\"input[data-group='table1-dopamine']\").checked")
    box.uncheck()
    pg.wait("() => worminator.status.removed.length === 2")
    # shift-click traces a cell
    xy = pg.js("() => worminator.cellClientXY('RIML')")
    pg.page.keyboard.down("Shift")
    pg.page.mouse.click(xy["x"], xy["y"])
    pg.page.keyboard.up("Shift")
    assert "RIML" in pg.js("() => worminator.traces")
    assert "RIML" in pg.page.locator("#trace-list").inner_text()
    # layouts switch on the page
    pg.page.select_option("#layout", "body")
    pg.page.select_option("#layout", "class")
    pg.page.locator("#speed").fill("1")  # log10: x10
    pg.page.locator("#speed").dispatch_event("change")
    pg.wait("() => worminator.status.speed === 10")
    pg.check_clean()


def test_replay_page(saved_run_path, open_page, warm_kernels):
    from worminator.viz.driver import ReplayDriver
    from worminator.viz.server import ServerThread

    with ServerThread(ReplayDriver.from_file(saved_run_path, speed=10.0), port=0) as srv:
        pg = open_page(srv)
        assert pg.page.locator("#seek-box").is_visible()
        assert pg.page.locator("#robot-box").is_visible()  # two robots
        pg.wait("() => worminator.frame.tick > 3")
        assert pg.js("() => worminator.frame.nCells") == 0
        pg.check_clean()


@pytest.fixture(scope="module")
def saved_run_path(tmp_path_factory, celegans):
    from worminator.loop import ClosedLoop, LoopConfig

    path = tmp_path_factory.mktemp("replay") / "run.parquet"
    ClosedLoop(LoopConfig(n_robots=2, duration_s=10.0, seed=1), connectome=celegans).run().save(path)
    return path
