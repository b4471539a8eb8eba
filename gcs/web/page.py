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


def _threshold_lines(fig: Any, lines: list[tuple[str, str, str]]) -> dict[str, Span]:
    """Horizontal lines (name, colour, dash) on ``fig``; placed by :meth:`Page.sync`."""
    spans = {}
    for name, colour, dash in lines:
        spans[name] = Span(
            location=0.0, dimension="width", line_color=colour, line_dash=dash, line_width=1.5,
            name=name,
        )  # fmt: skip
        fig.add_layout(spans[name])
    return spans


def _time_figure(title: str, t_range: DataRange1d, height: int = 170, **kw: Any) -> Any:
    return figure(title=title, width=760, height=height, x_range=t_range,
                  tools="pan,xwheel_zoom,box_zoom,reset", **kw)  # fmt: skip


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


class Page:
    """One browser tab's document: its figures, and :meth:`sync` to follow the feed."""

    def __init__(self, feed: Feed, title: str, replay: bool, doc: Document) -> None:
        self.feed, self.replay = feed, replay
        self.src = {
            name: ColumnDataSource(data=buf.columns([]), name=name)
            for name, buf in feed.series().items()
        }
        self.window = ColumnDataSource(data={"north": [], "east": []}, name="window")
        self.t_range = DataRange1d(range_padding=0.02)
        self.cursors: dict[str, Cursor] = {}
        self.version = -1
        self.top, self.alt = self._track_figures()
        self.p_fig, self.psi_fig, self.spans = self._index_figures()
        self.band = self._law_band()
        self.status = Div(text="", name="status", width=330)
        self.messages = Div(text="", width=760, height=180, styles={"overflow-y": "auto"})
        self.slider = self._slider() if replay else None
        heading = Div(text=f"<h2 style='margin:4px'>{html.escape(title)}</h2>")
        plots = [self.alt, self.p_fig, self.psi_fig, self.band, self.messages]
        right = column(self.slider, *plots) if self.slider is not None else column(*plots)
        doc.add_root(column(heading, row(column(self.top, self.status), right)))
        doc.title = title

    def _track_figures(self) -> tuple[Any, Any]:
        top = figure(
            title="track, top view (flown: green, reference: grey)", width=430, height=430,
            match_aspect=True, x_axis_label="east [m]", y_axis_label="north [m]",
            tools="pan,wheel_zoom,box_zoom,reset,save",
        )  # fmt: skip
        alt = _time_figure("altitude", self.t_range, y_axis_label="up [m]")
        for fig, x, y in ((top, "east", "north"), (alt, "t", "up")):
            fig.line(x, y, source=self.src["reference"], color="#888", line_dash="dashed")
            fig.line(x, y, source=self.src["track"], color="#2ca02c", line_width=2)
        top.scatter("east", "north", source=self.window, color="#1f3a93", size=3)
        return top, alt

    def _index_figures(self) -> tuple[Any, Any, dict[str, Span]]:
        p_fig = _time_figure("P (red: P_th, orange: switch back below)", self.t_range)
        p_fig.line("t", "P", source=self.src["p"], color="#1f77b4", line_width=1.5)
        psi_fig = _time_figure("Psi (orange: medium tier, red: high tier)", self.t_range)
        psi_fig.line("t", "Psi", source=self.src["psi"], color="#7b3294", line_width=1.5)
        spans = _threshold_lines(p_fig, [("p_th", "#d62728", "dashed"),
                                         ("p_back", "#ff7f0e", "dotted")])  # fmt: skip
        spans |= _threshold_lines(psi_fig, [("psi_high", "#d62728", "dashed"),
                                            ("psi_medium", "#ff7f0e", "dotted")])  # fmt: skip
        for fig in (p_fig, psi_fig):  # each event as a vertical line
            fig.vspan(x="t", source=self.src["events"], line_color="#999", line_alpha=0.6)
        return p_fig, psi_fig, spans

    def _law_band(self) -> Any:
        band = _time_figure("law in charge (blue: Euler, orange: geometric) and events",
                            self.t_range, height=190 if self.replay else 150,
                            x_axis_label=TIME_LABEL)  # fmt: skip
        colours = linear_cmap("value", LAW_COLOURS, 0.0, 1.0)
        marks = factor_cmap("kind", EVENT_COLOURS, EVENT_KINDS)
        rows = [(FLOWN_Y, "flown", "law", "events")]
        if self.replay:
            rows.append((WHAT_IF_Y, "what-if", "what_if_law", "what_if"))
        markers = []
        for y, _label, law, events in rows:
            band.quad(left="start", right="end", bottom=y - 0.5, top=y + 0.5,
                      source=self.src[law], fill_color=colours, line_color=None)  # fmt: skip
            markers.append(band.scatter("t", y, source=self.src[events], size=11,
                                        marker="inverted_triangle", color=marks))  # fmt: skip
        ticks = {y: label for y, label, _, _ in rows}
        band.yaxis.ticker = FixedTicker(ticks=list(ticks))
        band.yaxis.major_label_overrides = ticks
        band.add_tools(HoverTool(renderers=markers, tooltips=[("", "@text")]))
        return band

    def _slider(self) -> RangeSlider:
        """The replay's time window: narrows the time axes, marks the track inside it."""
        slider = RangeSlider(title=TIME_LABEL + " window", start=0.0, end=1.0,
                             value=(0.0, 1.0), step=0.1, width=760, name="slider")  # fmt: skip

        def narrow(_attr: str, _old: Any, new: tuple[float, float]) -> None:
            lo, hi = new
            self.t_range.start, self.t_range.end = lo, hi
            rows = [r for r in self.feed.track.rows if lo <= r[0] <= hi]
            self.window.data = {"north": [r[1] for r in rows], "east": [r[2] for r in rows]}

        slider.on_change("value", narrow)
        return slider

    def sync(self) -> None:
        """Stream what the feed got since the last call (replace what it decimated)."""
        out, info = self.feed.delta(self.cursors, self.version)
        for name, (replace, cols) in out.items():
            if replace:
                self.src[name].data = cols
            else:
                self.src[name].stream(cast(Any, cols))
        if info is None:
            return
        self.version = info["version"]
        for name, span in self.spans.items():
            span.location = getattr(info["thresholds"], name)
        self.status.text = _status_html(info, self.feed.missing)
        self.messages.text = _messages_html(info["messages"])
        if self.slider is not None:
            times = [r[0] for r in self.feed.track.rows] + [r[0] for r in self.feed.p.rows]
            if times:
                lo, hi = min(times), max(times)
                self.slider.update(start=lo, end=max(hi, lo + 0.1), value=(lo, hi))

    def mark_missing(self) -> None:
        """A log is whole: a plot with nothing now says what it lacks."""
        shown = {self.top: self.feed.track, self.alt: self.feed.track, self.p_fig: self.feed.p,
                 self.psi_fig: self.feed.psi, self.band: self.feed.law}  # fmt: skip
        for fig, buf in shown.items():
            if not buf.rows:
                fig.title.text = f"{fig.title.text}: {self.feed.missing}"


def build_page(feed: Feed, title: str, replay: bool) -> Any:
    """The Bokeh application function: fills one document for one browser tab."""

    def build(doc: Document) -> None:
        page = Page(feed, title, replay, doc)
        page.sync()
        if replay:
            page.mark_missing()
        else:
            doc.add_periodic_callback(page.sync, REFRESH_MS)

    return build
