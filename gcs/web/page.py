"""The web view's page: a Bokeh document per browser tab, fed from a :class:`Feed`.

Each tab gets its own document, built from what the feed holds now (so a
page opened late, or reopened, shows the flight from its start), then a
periodic callback (``REFRESH_MS``) streams what arrived since
(``ColumnDataSource.stream``; a decimated buffer is replaced whole). What it
shows: the top view (east, north [m]) and the altitude over time, flown
against the reference; P with P_th and the switch-back line (hysteresis *
P_th); Psi with its medium and high tiers; the law in charge as a coloured
band, each warning, switch and switch-back a marker whose hover text is its
STATUSTEXT (with ``--what-if``, a second band with the re-decided law and
events); the status (mode, armed, mission item, battery...) and the last
messages (failsafes in red). For a log, a time slider narrows the window.

Model names (``name=``) are the contract the browser test reads back:
``track``, ``reference``, ``p``, ``psi``, ``law``, ``events``, ``what_if``,
``what_if_law`` (data sources) and ``p_th``, ``p_back``, ``psi_medium``,
``psi_high`` (threshold lines), ``status``, ``window``.
"""

from __future__ import annotations

import html
from typing import Any, cast

from bokeh.document import Document
from bokeh.layouts import column, row
from bokeh.models import ColumnDataSource, DataRange1d, FixedTicker, HoverTool
from bokeh.models.annotations import Span
from bokeh.models.widgets import Div, RangeSlider
from bokeh.plotting import figure
from bokeh.transform import factor_cmap, linear_cmap

from gcs.web.buffers import Cursor
from gcs.web.feed import Feed

__all__ = ["REFRESH_MS", "build_page"]

REFRESH_MS = 100  # about 10 Hz, the rate of the switch telemetry
LAW_COLOURS = ("#9ecae1", "#fd8d3c")  # euler, geometric
EVENT_KINDS = ["warning", "switch", "switch_back"]
EVENT_COLOURS = ["#d4a000", "#d62728", "#2ca02c"]
FLOWN_Y, WHAT_IF_Y = 0.5, -0.7  # the bands' middles on the law band's axis
MESSAGES_SHOWN = 12
TIME_LABEL = "vehicle time [s]"


def _lines(fig: Any, names: list[tuple[str, str, str, str]]) -> dict[str, Span]:
    spans = {}
    for name, colour, dash, _label in names:
        span = Span(
            location=0.0,
            dimension="width",
            line_color=colour,
            line_dash=dash,
            line_width=1.5,
            name=name,
        )
        fig.add_layout(span)
        spans[name] = span
    return spans


def _status_html(info: dict[str, Any], missing: str) -> str:
    status, th = info["status"], info["thresholds"]
    keys = [
        "mode",
        "armed",
        "mission item",
        "battery",
        "law",
        "tier",
        "energy",
        "position",
        "what-if",
    ]
    cells = "".join(
        f"<tr><td><b>{html.escape(k)}</b></td><td>{html.escape(status.get(k, missing))}</td></tr>"
        for k in keys
        if k != "what-if" or k in status
    )
    cells += (
        f"<tr><td><b>thresholds</b></td><td>P_th {th.p_th:g}, back {th.p_back:g}, "
        f"Psi {th.psi_medium:g} / {th.psi_high:g} ({th.source})</td></tr>"
    )
    cells += f"<tr><td><b>messages</b></td><td>{info['messages_total']}</td></tr>"
    return f"<table class='status'>{cells}</table>"


def _messages_html(messages: list[tuple[float, int, str]]) -> str:
    if not messages:
        return "<i>no messages yet</i>"
    lines = []
    for t, severity, text in messages[-MESSAGES_SHOWN:]:
        colour = "#c00" if severity <= 4 else "#333"  # MAV_SEVERITY_WARNING or worse
        stamp = f"{t:8.2f} s" if t > float("-inf") else "       -"
        lines.append(f"<div style='color:{colour}'><tt>{stamp}</tt> {html.escape(text)}</div>")
    return "".join(lines)


def build_page(feed: Feed, title: str, replay: bool) -> Any:
    """The Bokeh application function: fills one document for one browser tab."""

    def build(doc: Document) -> None:
        src = {
            name: ColumnDataSource(data=buf.columns([]), name=name)
            for name, buf in feed.series().items()
        }
        window = ColumnDataSource(data={"north": [], "east": []}, name="window")
        t_range = DataRange1d(range_padding=0.02)

        top = figure(
            title="track, top view (flown: green, reference: grey)",
            width=430,
            height=430,
            match_aspect=True,
            x_axis_label="east [m]",
            y_axis_label="north [m]",
            tools="pan,wheel_zoom,box_zoom,reset,save",
        )
        top.line("east", "north", source=src["reference"], color="#888", line_dash="dashed")
        top.line("east", "north", source=src["track"], color="#2ca02c", line_width=2)
        top.scatter("east", "north", source=window, color="#1f3a93", size=3)

        alt = figure(
            title="altitude",
            width=760,
            height=170,
            x_range=t_range,
            y_axis_label="up [m]",
            tools="pan,xwheel_zoom,box_zoom,reset",
        )
        alt.line("t", "up", source=src["reference"], color="#888", line_dash="dashed")
        alt.line("t", "up", source=src["track"], color="#2ca02c", line_width=2)

        p_fig = figure(
            title="P (red: P_th, orange: switch back below)",
            width=760,
            height=170,
            x_range=t_range,
            tools="pan,xwheel_zoom,box_zoom,reset",
        )
        p_fig.line("t", "P", source=src["p"], color="#1f77b4", line_width=1.5)
        psi_fig = figure(
            title="Psi (orange: medium tier, red: high tier)",
            width=760,
            height=170,
            x_range=t_range,
            tools="pan,xwheel_zoom,box_zoom,reset",
        )
        psi_fig.line("t", "Psi", source=src["psi"], color="#7b3294", line_width=1.5)
        spans = _lines(
            p_fig, [("p_th", "#d62728", "dashed", ""), ("p_back", "#ff7f0e", "dotted", "")]
        )
        spans |= _lines(
            psi_fig,
            [("psi_high", "#d62728", "dashed", ""), ("psi_medium", "#ff7f0e", "dotted", "")],
        )

        band = figure(
            title="law in charge (blue: Euler, orange: geometric) and events",
            width=760,
            height=150 if not replay else 190,
            x_range=t_range,
            x_axis_label=TIME_LABEL,
            tools="pan,xwheel_zoom,reset",
        )
        colours = linear_cmap("value", LAW_COLOURS, 0.0, 1.0)
        band.quad(
            left="start",
            right="end",
            bottom=0.0,
            top=1.0,
            source=src["law"],
            fill_color=colours,
            line_color=None,
        )
        marks = factor_cmap("kind", EVENT_COLOURS, EVENT_KINDS)
        ev = band.scatter(
            "t", FLOWN_Y, source=src["events"], marker="inverted_triangle", size=11, color=marks
        )
        ticks = {FLOWN_Y: "flown"}
        if replay:
            band.quad(
                left="start",
                right="end",
                bottom=WHAT_IF_Y - 0.5,
                top=WHAT_IF_Y + 0.5,
                source=src["what_if_law"],
                fill_color=colours,
                line_color=None,
            )
            band.scatter(
                "t",
                WHAT_IF_Y,
                source=src["what_if"],
                marker="inverted_triangle",
                size=11,
                color=marks,
            )
            ticks[WHAT_IF_Y] = "what-if"
        band.yaxis.ticker = FixedTicker(ticks=list(ticks))
        band.yaxis.major_label_overrides = ticks  # type: ignore[assignment]
        band.add_tools(HoverTool(renderers=[ev], tooltips=[("", "@text")]))
        for fig in (p_fig, psi_fig):
            fig.vspan(x="t", source=src["events"], line_color="#999", line_alpha=0.6)

        status = Div(text="", name="status", width=330)
        messages = Div(text="", width=760, height=180, styles={"overflow-y": "auto"})
        head = Div(text=f"<h2 style='margin:4px'>{html.escape(title)}</h2>")
        controls: list[Any] = []
        if replay:
            slider = RangeSlider(
                title=TIME_LABEL + " window",
                start=0.0,
                end=1.0,
                value=(0.0, 1.0),
                step=0.1,
                width=760,
                name="slider",
            )
            controls.append(slider)

            def narrow(_attr: str, _old: Any, new: tuple[float, float]) -> None:
                lo, hi = new
                t_range.start, t_range.end = lo, hi
                rows = [r for r in feed.track.rows if lo <= r[0] <= hi]
                window.data = {"north": [r[1] for r in rows], "east": [r[2] for r in rows]}

            slider.on_change("value", narrow)

        doc.add_root(
            column(
                head,
                row(column(top, status), column(*controls, alt, p_fig, psi_fig, band, messages)),
            )
        )
        doc.title = title

        cursors: dict[str, Cursor] = {}
        version = [-1]

        def sync() -> None:
            out, info = feed.delta(cursors, version[0])
            for name, (replace, cols) in out.items():
                if replace:
                    src[name].data = cols
                else:
                    src[name].stream(cast(Any, cols))
            if info is None:
                return
            version[0] = info["version"]
            th = info["thresholds"]
            for name in ("p_th", "p_back", "psi_medium", "psi_high"):
                spans[name].location = getattr(th, name)
            status.text = _status_html(info, feed.missing)
            messages.text = _messages_html(info["messages"])
            if replay and controls:
                times = [r[0] for r in feed.track.rows] + [r[0] for r in feed.p.rows]
                if times:
                    lo, hi = min(times), max(times)
                    controls[0].update(start=lo, end=max(hi, lo + 0.1), value=(lo, hi))

        sync()
        if not replay:
            doc.add_periodic_callback(sync, REFRESH_MS)
            return
        shown = {top: feed.track, alt: feed.track, p_fig: feed.p, psi_fig: feed.psi,
                 band: feed.law}  # fmt: skip
        for fig, buf in shown.items():  # a log is whole: what is empty now is not in it
            if not buf.rows:
                fig.title.text = f"{fig.title.text}: {feed.missing}"  # type: ignore[union-attr]

    return build
