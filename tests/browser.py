"""Open a page in headless Chromium (Debian's ``chromium``): DOM after load, console messages, screenshot.

One browser serves a whole test session (the ``browser`` fixture of tests/_shared_artifacts.py): starting
Chromium costs about a CPU-second, a page a fraction of that. The tests drive it over the DevTools
protocol on a pipe (``--remote-debugging-pipe``: JSON messages ending in NUL on file descriptors 3 and 4),
so nothing listens on a port and only the standard library is needed. Each page gets a fresh tab in a
fresh browser context (its own cookies and storage). Tests that use it skip cleanly where no Chromium is
installed. Started as root with no sandbox, no GPU and every background network feature off, in a
throw-away profile: the page itself must need nothing else.
"""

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
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--hide-scrollbars", "--remote-debugging-pipe"]
TIMEOUT_S = 120.0


def chromium() -> str:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        found = shutil.which(name)
        if found:
            return found
    pytest.skip("no headless Chromium (apt-get install chromium)")


@dataclass
class Opened:
    dom: str
    console: list[str]  # every console line (log, warning, error, uncaught exception)
    screenshot: np.ndarray  # (H, W, 3) uint8
    png: bytes  # the screenshot as Chromium encoded it


class BrowserError(RuntimeError):
    pass


class Browser:
    """One headless Chromium process; ``open(page)`` loads a file in a new tab and reads it back."""

    def __init__(self) -> None:
        self._profile = tempfile.TemporaryDirectory(prefix="chromium-")
        to_chrome_r, self._to_chrome = os.pipe()
        self._from_chrome, from_chrome_w = os.pipe()
        # The DevTools pipe: Chromium reads fd 3 and writes fd 4. bash puts Chromium's ends there before
        # exec (no preexec_fn, which is not safe once a test has started threads); above 4 first, so that
        # neither is overwritten on the way.
        to_chrome_r, from_chrome_w = _above_4(to_chrome_r), _above_4(from_chrome_w)
        on_3_and_4 = f'exec "$0" "$@" 3<&{to_chrome_r} 4>&{from_chrome_w} {to_chrome_r}<&- {from_chrome_w}>&-'
        cmd = ["bash", "-c", on_3_and_4, chromium(), *FLAGS, f"--user-data-dir={self._profile.name}",
               "about:blank"]
        self._proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                      stderr=subprocess.DEVNULL, cwd=self._profile.name,
                                      pass_fds=(to_chrome_r, from_chrome_w))
        os.close(to_chrome_r)
        os.close(from_chrome_w)
        self._buffer = b""
        self._next_id = 0
        self._events: list[dict] = []

    # ------------------------------------------------------------------ the protocol
    def _send(self, method: str, params: dict | None = None, session: str | None = None) -> int:
        self._next_id += 1
        msg = {"id": self._next_id, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        os.write(self._to_chrome, json.dumps(msg).encode() + b"\0")
        return self._next_id

    def _read(self, deadline: float) -> dict:
        while b"\0" not in self._buffer:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([self._from_chrome], [], [], left)[0]:
                raise BrowserError(f"chromium did not answer in {TIMEOUT_S:g} s")
            chunk = os.read(self._from_chrome, 1 << 16)
            if not chunk:
                raise BrowserError(f"chromium closed the DevTools pipe (exit {self._proc.poll()})")
            self._buffer += chunk
        raw, self._buffer = self._buffer.split(b"\0", 1)
        return json.loads(raw)

    def call(self, method: str, params: dict | None = None, session: str | None = None) -> dict:
        """Send one command and return its result; events that arrive meanwhile are kept."""
        want = self._send(method, params, session)
        deadline = time.monotonic() + TIMEOUT_S
        while True:
            msg = self._read(deadline)
            if msg.get("id") == want:
                if "error" in msg:
                    raise BrowserError(f"{method}: {msg['error']}")
                return msg.get("result", {})
            if "method" in msg:
                self._events.append(msg)

    def _wait_event(self, method: str, session: str) -> dict:
        deadline = time.monotonic() + TIMEOUT_S
        while True:
            for k, ev in enumerate(self._events):
                if ev["method"] == method and ev.get("sessionId") == session:
                    return self._events.pop(k)
            msg = self._read(deadline)
            if "method" in msg:
                self._events.append(msg)

    # ------------------------------------------------------------------ pages
    def open(self, page: Path, width: int = 1200, height: int = 2400) -> Opened:
        """Load ``page`` in a fresh tab of a ``width`` x ``height`` window; DOM, console and screenshot
        once the load event has run (the report pages count their decoded figures on load)."""
        from PIL import Image

        context = self.call("Target.createBrowserContext")["browserContextId"]
        target = self.call("Target.createTarget", {"url": "about:blank", "browserContextId": context})
        session = self.call("Target.attachToTarget", {"targetId": target["targetId"], "flatten": True})
        s = session["sessionId"]
        try:
            for domain in ("Page", "Runtime", "Log"):
                self.call(f"{domain}.enable", session=s)
            self.call("Emulation.setDeviceMetricsOverride",
                      {"width": width, "height": height, "deviceScaleFactor": 1, "mobile": False}, s)
            self._events = [e for e in self._events if e.get("sessionId") != s]  # about:blank's own
            nav = self.call("Page.navigate", {"url": page.resolve().as_uri()}, s)
            if nav.get("errorText"):
                raise BrowserError(f"{page}: {nav['errorText']}")
            self._wait_event("Page.loadEventFired", s)
            settled = "new Promise(r => setTimeout(() => r(document.documentElement.outerHTML), 0))"
            dom = self.call("Runtime.evaluate", {"expression": settled, "awaitPromise": True,
                                                 "returnByValue": True}, s)["result"]["value"]
            png = base64.b64decode(self.call("Page.captureScreenshot", {"format": "png"}, s)["data"])
            console = [_console_line(e) for e in self._events if e.get("sessionId") == s
                       and e["method"] in ("Runtime.consoleAPICalled", "Runtime.exceptionThrown",
                                           "Log.entryAdded")]
        finally:
            self._events = [e for e in self._events if e.get("sessionId") != s]
            self.call("Target.closeTarget", {"targetId": target["targetId"]})
            self.call("Target.disposeBrowserContext", {"browserContextId": context})
        rgb = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))
        return Opened(dom, [c for c in console if c], rgb, png)

    def close(self) -> None:
        try:
            self.call("Browser.close")
        except (BrowserError, OSError):
            pass
        try:
            self._proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait()
        os.close(self._to_chrome)
        os.close(self._from_chrome)
        self._profile.cleanup()


def _above_4(fd: int) -> int:
    import fcntl

    moved = fcntl.fcntl(fd, fcntl.F_DUPFD_CLOEXEC, 5)
    os.close(fd)
    return moved


def _console_line(event: dict) -> str:
    """One line per console message or uncaught exception, like Chromium's own console log."""
    p = event["params"]
    if event["method"] == "Runtime.consoleAPICalled":
        text = " ".join(str(a.get("value", a.get("description", ""))) for a in p.get("args", []))
        return f"console.{p['type']}: {text}"
    if event["method"] == "Runtime.exceptionThrown":
        d = p["exceptionDetails"]
        text = (d.get("exception", {}).get("description") or d.get("text", "")).splitlines()[0]
        return f"uncaught: {text} ({d.get('url', '')}:{d.get('lineNumber', 0) + 1})"
    entry = p["entry"]
    if entry["level"] == "verbose":  # performance hints ("violation"), not messages of the page
        return ""
    return f"{entry['source']}.{entry['level']}: {entry['text']} ({entry.get('url', '')})"
