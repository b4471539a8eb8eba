"""The web view's server: Bokeh's, on 127.0.0.1, in a thread of its own.

The port is bound before the thread starts (0: any free one), so the URL is
known at once. The page's scripts and styles (BokehJS) are served by the
same server from the installed ``bokeh`` package: nothing comes from the
network. The server only reads the :class:`~gcs.web.feed.Feed`; the link
thread that fills it never waits on a browser.
"""

from __future__ import annotations

import asyncio
import threading
from typing import Any

from gcs.web import WebError
from gcs.web.feed import Feed
from gcs.web.page import build_page

__all__ = ["WebView"]

HOST = "127.0.0.1"


class WebView:
    """Serve the page for ``feed`` at :attr:`url` until :meth:`stop`."""

    def __init__(self, feed: Feed, title: str, port: int, replay: bool = False) -> None:
        from bokeh.server.util import bind_sockets

        self.feed = feed
        try:
            self._sockets, self.port = bind_sockets(HOST, port)
        except OSError as exc:
            raise WebError(f"--web-port {port}: {exc.strerror or exc}") from None
        self.url = f"http://{HOST}:{self.port}/"
        self._app = build_page(feed, title, replay)
        self._loop: Any = None
        self._ready = threading.Event()
        self._thread = threading.Thread(target=self._run, name="gcs-web", daemon=True)

    def start(self) -> WebView:
        self._thread.start()
        if not self._ready.wait(timeout=30.0):
            raise WebError("the web view's server did not start")
        return self

    def _run(self) -> None:
        from bokeh.application import Application
        from bokeh.application.handlers.function import FunctionHandler
        from bokeh.server.server import BaseServer
        from bokeh.server.tornado import BokehTornado
        from tornado.httpserver import HTTPServer
        from tornado.ioloop import IOLoop

        asyncio.set_event_loop(asyncio.new_event_loop())
        loop = IOLoop.current()
        origins = [f"{HOST}:{self.port}", f"localhost:{self.port}"]
        app = BokehTornado({"/": Application(FunctionHandler(self._app))},
                           extra_websocket_origins=origins)  # fmt: skip
        http = HTTPServer(app)
        http.add_sockets(self._sockets)
        server = BaseServer(loop, app, http)
        server.start()
        self._loop = loop
        self._ready.set()
        try:
            loop.start()
        finally:
            server.stop()
            http.stop()
            loop.close(all_fds=True)

    def stop(self) -> None:
        if self._loop is not None and self._thread.is_alive():
            self._loop.add_callback(self._loop.stop)
            self._thread.join(timeout=10.0)
        for sock in self._sockets:
            sock.close()
