"""Headless Chromium for the tests, driven over the DevTools protocol (CDP).

The browser is Debian's ``chromium``; it is started with
``--remote-debugging-port=0`` and its first stderr lines name the websocket
it listens on. The client is tornado's websocket client (tornado comes with
Bokeh): one socket to the browser, a page attached in "flat" mode, and
``Runtime.evaluate`` / ``Page.captureScreenshot`` sent with its session id.
Every wait has a timeout; :meth:`Chromium.close` ends the browser process.
"""

from __future__ import annotations

import asyncio
import base64
import json
import os
import re
import shutil
import subprocess
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from tornado.websocket import websocket_connect

__all__ = ["Chromium", "find_chromium"]

DEVTOOLS = re.compile(r"DevTools listening on (ws://\S+)")
NAMES = ("chromium", "chromium-browser", "google-chrome", "headless_shell")


def find_chromium() -> str | None:
    """The browser's path, or None (CHROMIUM names one explicitly)."""
    if os.environ.get("CHROMIUM"):
        return os.environ["CHROMIUM"]
    for name in NAMES:
        if path := shutil.which(name):
            return path
    return None


class Chromium:
    """A headless browser with one page (tab) attached."""

    def __init__(self, binary: str, width: int = 1250, height: int = 830) -> None:
        self._profile = tempfile.TemporaryDirectory(prefix="chromium-", ignore_cleanup_errors=True)
        self.proc = subprocess.Popen(
            [
                binary,
                "--headless",
                "--no-sandbox",
                "--disable-gpu",
                "--no-first-run",
                "--disable-dev-shm-usage",
                "--remote-debugging-address=127.0.0.1",
                "--remote-debugging-port=0",
                f"--user-data-dir={self._profile.name}",
                f"--window-size={width},{height}",
                "about:blank",
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        self.stderr: list[str] = []
        found = threading.Event()
        url: list[str] = []

        def pump() -> None:
            assert self.proc.stderr is not None
            for line in self.proc.stderr:
                self.stderr.append(line.rstrip())
                if (m := DEVTOOLS.search(line)) and not url:
                    url.append(m.group(1))
                    found.set()

        threading.Thread(target=pump, daemon=True).start()
        if not found.wait(timeout=60.0):
            self.close()
            raise RuntimeError(
                "chromium did not open its DevTools socket:\n" + "\n".join(self.stderr[-20:])
            )
        self._loop = asyncio.new_event_loop()

        async def connect() -> Any:
            return await websocket_connect(url[0], max_message_size=1 << 27)

        self._ws = self._run(connect(), 30.0)
        self._id = 0
        self.session: str | None = None
        self.size = (width, height)

    def _run(self, coro: Any, timeout_s: float) -> Any:
        return self._loop.run_until_complete(asyncio.wait_for(coro, timeout_s))

    async def _read(self) -> Any:
        return await self._ws.read_message()

    def call(
        self, method: str, params: dict[str, Any] | None = None, timeout_s: float = 30.0
    ) -> dict[str, Any]:
        """Send one CDP command (to the page once one is open); its result."""
        self._id += 1
        msg: dict[str, Any] = {"id": self._id, "method": method, "params": params or {}}
        if self.session is not None and not method.startswith("Target."):
            msg["sessionId"] = self.session
        self._ws.write_message(json.dumps(msg))
        end = time.monotonic() + timeout_s
        while True:
            raw = self._run(self._read(), max(0.1, end - time.monotonic()))
            if raw is None:
                raise RuntimeError("chromium closed the DevTools socket")
            reply = json.loads(raw)
            if reply.get("id") == self._id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return dict(reply.get("result", {}))

    def open(self, url: str) -> None:
        """Open ``url`` in a new tab and attach to it (closing the tab before, if any)."""
        if self.session is not None:
            self.call("Target.closeTarget", {"targetId": self._target})
        self._target = self.call("Target.createTarget", {"url": "about:blank"})["targetId"]
        self.session = self.call(
            "Target.attachToTarget", {"targetId": self._target, "flatten": True}
        )["sessionId"]
        width, height = self.size
        self.call(
            "Emulation.setDeviceMetricsOverride",
            {"width": width, "height": height, "deviceScaleFactor": 1, "mobile": False},
        )
        self.call("Page.navigate", {"url": url})

    def evaluate(self, expression: str) -> Any:
        """The JSON value of a JavaScript expression in the page."""
        result = self.call(
            "Runtime.evaluate",
            {"expression": expression, "returnByValue": True, "awaitPromise": True},
        )
        if "exceptionDetails" in result:
            raise RuntimeError(f"in the page: {result['exceptionDetails']}")
        return result["result"].get("value")

    def screenshot(self, path: Path) -> None:
        data = self.call("Page.captureScreenshot", {"format": "png", "captureBeyondViewport": True})
        path.write_bytes(base64.b64decode(data["data"]))

    def close(self) -> None:
        if getattr(self, "_ws", None) is not None:
            self._ws.close()
            self._loop.close()
            self._ws = None
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10)
        self._profile.cleanup()

    def __enter__(self) -> Chromium:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()
