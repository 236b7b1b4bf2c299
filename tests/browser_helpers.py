"""Headless Chromium for the page tests (tests/test_report.py, tests/test_replay.py): driven over the
DevTools protocol on a pipe (fds 3 and 4), no extra Python package."""

from __future__ import annotations

import base64
import io
import json
import os
import select
import shutil
import subprocess
import tempfile
import time

__all__ = ["chromium", "Browser", "open_page", "png_colours", "screenshot"]


def chromium() -> str | None:
    """The Chromium executable on the PATH, or None."""
    for name in ("chromium", "chromium-browser", "google-chrome"):
        if shutil.which(name):
            return shutil.which(name)
    return None


class Browser:
    """Headless Chromium driven over the DevTools protocol on a pipe (fds 3 and 4).

    WebGL runs on SwiftShader (software), so a 3D scene renders without a GPU."""

    def __init__(self, exe: str):
        self.profile = tempfile.mkdtemp(prefix="spherectl-chromium-")
        r3, self._w = os.pipe()
        self._r, w4 = os.pipe()

        def remap():
            a, b = os.dup(r3), os.dup(w4)
            os.dup2(a, 3)
            os.dup2(b, 4)

        self.proc = subprocess.Popen(
            [exe, "--headless", "--no-sandbox", "--disable-gpu", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
             "--disable-quic", "--no-first-run", "--disable-background-networking", "--disable-component-update",
             "--disable-sync", f"--user-data-dir={self.profile}", "--remote-debugging-pipe", "about:blank"],
            preexec_fn=remap, pass_fds=(3, 4), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        os.close(r3)
        os.close(w4)
        self._buf, self._id, self.events = b"", 0, []

    def call(self, method, params=None, session=None, timeout=60.0):
        self._id += 1
        msg = {"id": self._id, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        os.write(self._w, json.dumps(msg).encode() + b"\0")
        deadline = time.monotonic() + timeout
        while True:
            m = self._next(deadline)
            if m.get("id") == self._id:
                if "error" in m:
                    raise RuntimeError(f"{method}: {m['error']}")
                return m["result"]
            self.events.append(m)

    def wait_for(self, event, deadline):
        while not any(e.get("method") == event for e in self.events):
            self.events.append(self._next(deadline))

    def evaluate(self, session, expression: str, timeout: float = 60.0):
        """The value of a JavaScript *expression* (awaited when it is a promise)."""
        res = self.call("Runtime.evaluate", {"returnByValue": True, "awaitPromise": True, "expression": expression},
                        session=session, timeout=timeout)
        if "exceptionDetails" in res:
            raise RuntimeError(f"script failed: {res['exceptionDetails']}")
        return res["result"].get("value")

    def errors(self) -> list:
        """Script exceptions and console or load errors seen so far."""
        return [e for e in self.events if e.get("method") == "Runtime.exceptionThrown"
                or (e.get("method") == "Log.entryAdded" and e["params"]["entry"]["level"] == "error")]

    def requests(self) -> list[str]:
        """URLs of every request the page made."""
        return [e["params"]["request"]["url"] for e in self.events if e.get("method") == "Network.requestWillBeSent"]

    def _next(self, deadline):
        while b"\0" not in self._buf:
            if not select.select([self._r], [], [], max(0.0, deadline - time.monotonic()))[0]:
                raise TimeoutError("chromium did not answer in time")
            chunk = os.read(self._r, 1 << 20)
            if not chunk:
                raise RuntimeError("chromium closed the DevTools pipe")
            self._buf += chunk
        raw, _, self._buf = self._buf.partition(b"\0")
        return json.loads(raw)

    def close(self):
        try:
            self.call("Browser.close", timeout=10)
        except (RuntimeError, TimeoutError, OSError):
            pass
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
        shutil.rmtree(self.profile, ignore_errors=True)


def open_page(browser: Browser, path, *, width: int = 1200, height: int = 2400) -> str:
    """Open the file *path* in a new tab (Page, Runtime, Log and Network events on); its session id."""
    target = browser.call("Target.createTarget", {"url": "about:blank"})["targetId"]
    session = browser.call("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
    for domain in ("Page", "Runtime", "Log", "Network"):
        browser.call(f"{domain}.enable", session=session)
    browser.call("Emulation.setDeviceMetricsOverride", {"width": width, "height": height, "deviceScaleFactor": 1,
                                                        "mobile": False}, session=session)
    browser.call("Page.navigate", {"url": path.as_uri()}, session=session)
    browser.wait_for("Page.loadEventFired", time.monotonic() + 120)
    # interactive figures unpack and draw after the load event: wait until each says it is ready
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not browser.evaluate(
            session, "Array.from(document.querySelectorAll('.plotly-graph-div')).every(d => d.dataset.ready === '1')"):
        time.sleep(0.25)
    return session


def png_colours(png: bytes) -> dict:
    """Pixel count per colour of a PNG screenshot, and the share that is not white."""
    from PIL import Image  # Pillow comes with matplotlib

    img = Image.open(io.BytesIO(png)).convert("RGB")
    colours = img.getcolors(maxcolors=1 << 24)
    total = img.width * img.height
    white = sum(c for c, rgb in colours if min(rgb) >= 250)
    return {"distinct": len(colours), "non_white_share": 1 - white / total}


def screenshot(browser: Browser, session, clip: dict | None = None) -> bytes:
    """A PNG of the page (or of *clip*: x, y, width, height in CSS pixels)."""
    params = {"format": "png"}
    if clip:
        params["clip"] = {**clip, "scale": 1}
    return base64.b64decode(browser.call("Page.captureScreenshot", params, session=session)["data"])
