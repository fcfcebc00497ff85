"""The dashboard as an operator uses it: `comets up` in a terminal, the page in a real headless Chromium."""

from __future__ import annotations

import os
import pty
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from bbcs import testing

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync"]
COMETS = [str(Path(sys.executable).with_name("comets"))]

pytestmark = pytest.mark.skipif(not Path(CHROMIUM).exists(),
                                reason="Debian's chromium is not installed (make test installs it)")


class Terminal:
    """A process on a pseudo-terminal, its output read as it comes (so it never blocks on a full pipe)."""

    def __init__(self, argv: list[str], log: Path) -> None:
        master, slave = pty.openpty()
        self.process = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=slave, stderr=log.open("w"))
        os.close(slave)
        self.master = master
        self.text = ""
        self._changed = threading.Condition()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        while True:
            try:
                chunk = os.read(self.master, 4096)
            except OSError:                      # the process closed the terminal
                chunk = b""
            with self._changed:
                if not chunk:
                    self.closed = True
                    self._changed.notify_all()
                    return
                self.text += chunk.decode(errors="replace")
                self._changed.notify_all()

    def wait_for(self, pattern: str, timeout: float) -> re.Match | None:
        deadline = time.monotonic() + timeout
        with self._changed:
            while (found := re.search(pattern, self.text, re.S)) is None:
                left = deadline - time.monotonic()
                if left <= 0 or getattr(self, "closed", False):
                    return None
                self._changed.wait(left)
            return found


def uav_positions(page) -> dict[str, tuple[float, float]]:
    return page.evaluate("""() => Object.fromEntries([...document.querySelectorAll('#uavs .uav')].map(
        (g) => [g.dataset.uav, [Number(g.dataset.east), Number(g.dataset.north)]]))""")


@pytest.mark.timeout(480)
def test_the_dashboard_of_a_running_system_in_chromium(tmp_path):
    from playwright.sync_api import sync_playwright

    endpoint = f"tcp/127.0.0.1:{testing.free_port()}"
    port = testing.free_port()
    up = Terminal([*COMETS, "up", "-l", endpoint, "--dashboard-port", str(port), "--data", str(tmp_path / "store")],
                  tmp_path / "up.log")
    try:
        welcome = up.wait_for(r"dashboard\s+(http://\S+).*Ctrl-C stops everything", 240)
        assert welcome is not None, (tmp_path / "up.log").read_text()[-3000:]
        url = welcome.group(1)
        assert url == f"http://127.0.0.1:{port}/"
        pids = [int(p) for p in re.findall(r"pid (\d+)", up.text)]
        assert len(pids) == 8                                # the 7 of test_up and the dashboard
        table = up.wait_for(r"uav\s+link\s+east.*(heron|karma|marvin)\s+ok", 60)
        assert table is not None, up.text[-2000:]            # the live status table, redrawn in the terminal

        with sync_playwright() as playwright:
            browser = playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_FLAGS)
            page = browser.new_page(viewport={"width": 1600, "height": 1000})
            requested: list[str] = []
            page.on("request", lambda request: requested.append(request.url))
            page.goto(url)
            page.wait_for_function("document.querySelectorAll('#uavs .uav').length === 3", timeout=60_000)
            before = uav_positions(page)
            assert set(before) == {"karma", "marvin", "heron"}
            page.wait_for_function("""(before) => [...document.querySelectorAll('#uavs .uav')].some((g) =>
                Math.hypot(g.dataset.east - before[g.dataset.uav][0], g.dataset.north - before[g.dataset.uav][1]) > 3)""",
                                   arg=before, timeout=60_000)
            after = uav_positions(page)
            moved = max(np.hypot(after[u][0] - before[u][0], after[u][1] - before[u][1]) for u in before)
            assert moved > 3
            page.wait_for_function("document.querySelectorAll('#front polyline').length > 0",
                                   timeout=240_000)            # the first fronts may hold only withheld regions
            #                                                    while DACLE confirms (slower on a busy machine)
            page.wait_for_function("document.querySelectorAll('#front-history polyline').length > 0",
                                   timeout=120_000)            # the next front: the first goes into the history
            withheld = re.search(r"(\d+) fire-like regions withheld", page.inner_text("#front-figures"))
            assert withheld is not None                         # the front was drawn to its end, withheld regions too
            assert page.eval_on_selector_all("#withheld polygon", "(shapes) => shapes.length") <= int(withheld.group(1))
            assert page.get_attribute("#mosaic", "href").startswith("/api/map.png")
            page.wait_for_function("""() => ['raw', 'stabilised'].every((kind) => [...document.querySelectorAll(
                `#video img.${kind}`)].some((img) => Number(img.dataset.loaded || 0) >= 2 && img.naturalWidth > 0))""",
                                   timeout=60_000)
            page.wait_for_function("document.querySelectorAll('#alarms .alarm').length > 0", timeout=60_000)
            assert re.search(r"motion \d+/\d+ ms", page.inner_text("#latency"))

            page.select_option("#command [name=uav]", "heron")
            page.select_option("#command [name=verb]", "look_at")
            page.fill("#command [name=target]", "50,50,0")
            page.fill("#command [name=dwell]", "5")
            page.click("#command button[type=submit]")
            page.wait_for_function("document.querySelector('#command-result').className !== ''", timeout=30_000)
            result = page.inner_text("#command-result")
            assert page.get_attribute("#command-result", "class") == "applied", result
            assert result.startswith("heron applied look_at") and "visual to pan" in result
            page.wait_for_function("[...document.querySelectorAll('#acks li')].some((li) => "
                                   "li.textContent.includes('(dashboard)'))", timeout=30_000)

            screenshot = tmp_path / "dashboard.png"
            page.screenshot(path=str(screenshot))
            browser.close()
        if os.environ.get("COMETS_SCREENSHOTS"):
            shutil.copy(screenshot, Path(os.environ["COMETS_SCREENSHOTS"]) / "dashboard.png")
        shot = cv2.imread(str(screenshot))
        assert shot.shape == (1000, 1600, 3) and shot.std() > 20
        local = (url.rstrip("/"), "ws://127.0.0.1", "data:")
        assert requested and all(r.startswith(local) for r in requested), [r for r in requested if not r.startswith(local)]

        up.process.send_signal(signal.SIGINT)
        assert up.process.wait(60) == 0
        for pid in pids:
            with pytest.raises(ProcessLookupError):
                os.kill(pid, 0)
    finally:
        if up.process.poll() is None:
            up.process.send_signal(signal.SIGINT)
            up.process.wait(60)
