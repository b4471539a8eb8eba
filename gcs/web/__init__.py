"""``--web`` of ``gcs watch``, ``gcs fly`` and ``gcs replay``: the switching in the browser.

:mod:`gcs.web.feed` folds MAVLink messages into bounded buffers,
:mod:`gcs.web.page` draws them as a Bokeh document per browser tab,
:mod:`gcs.web.server` serves it on 127.0.0.1. The command line uses only
what is here: the two options, :func:`open_view` and :func:`hold`. Bokeh
is imported only when a page is asked for.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, TypeVar

import click

if TYPE_CHECKING:
    from gcs.web.server import WebView

__all__ = ["DEFAULT_PORT", "WebError", "ask_for_track", "hold", "open_view", "web_options"]

DEFAULT_PORT = 5006  # Bokeh's own default
F = TypeVar("F", bound=Callable[..., Any])


class WebError(RuntimeError):
    """The page cannot be served (its port is taken): a usage error, exit 2."""


def web_options(f: F) -> F:
    """The ``--web`` and ``--web-port`` options of a command."""
    f = click.option("--web-port", type=click.IntRange(0, 65535), default=DEFAULT_PORT,
                     show_default=True,
                     help="Port of the --web page on 127.0.0.1 (0: any free one).")(f)  # fmt: skip
    f = click.option("--web", is_flag=True,
                     help="Show the switching in the browser: a page on 127.0.0.1, "
                     "its URL printed.")(f)  # fmt: skip
    return f


def open_view(title: str, port: int, say: Callable[[str], None], replay: bool = False) -> WebView:
    """Start serving the page (a fresh feed); ``say`` gets its URL."""
    from gcs.flightlog import NOT_IN_LOG
    from gcs.web.feed import Feed
    from gcs.web.server import WebView

    view = WebView(Feed(NOT_IN_LOG if replay else "-"), title, port, replay).start()
    say(f"web view: {view.url}")
    return view


def hold(view: WebView, say: Callable[[str], None]) -> None:
    """Keep serving until Ctrl-C, then stop the server."""
    say(f"web view: {view.url} stays up until Ctrl-C")
    try:
        while True:
            time.sleep(0.5)
    except KeyboardInterrupt:
        pass
    finally:
        view.stop()


def ask_for_track(conn: Any) -> None:
    """Ask the vehicle for the position and the reference at the rate ``gcs fly`` asks
    (the defaults are 1 Hz); a vehicle that refuses keeps its rates. No ack is awaited."""
    from pymavlink import mavutil

    from gcs.fly import TRACK_HZ

    m = mavutil.mavlink
    for msg_id in (m.MAVLINK_MSG_ID_LOCAL_POSITION_NED, m.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED):
        conn.mav.command_long_send(conn.target_system, conn.target_component or 1,
                                   m.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msg_id, 1e6 / TRACK_HZ,
                                   0, 0, 0, 0, 0)  # fmt: skip
