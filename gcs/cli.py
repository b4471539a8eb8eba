"""``gcs``: the ground-station command line.

``gcs sitl`` starts the SITL, ``gcs mission ...`` makes, reads and transfers
mission files, ``gcs trajectories`` lists the references missions are made
from, ``gcs fly`` flies a mission, ``gcs replay`` reads its tlog back;
``gcs param``, ``arm``/``disarm``/``takeoff``/``land``/``rtl``/``mode``, ``watch``
and ``log record`` drive and follow any vehicle; ``gcs log list``/``download``
fetch its flight logs.
"""

from __future__ import annotations

import contextlib
import math
import signal
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import click

from gcs.cpus import keep_off, sample_now
from gcs.signing import SIGNING_KEY, signing_key, signing_key_file
from gcs.sitlopts import SitlOptions, refuse_with, sitl_options
from gcs.web import web_options
from mavcontract.modes import MODES as PX4_MODES
from mavcontract.process import LazyChoice, exit_now, lazy, run_cli

# What a command needs is imported when it runs: `gcs --help` loads neither
# pymavlink nor numpy (a start-up of about 0.1 s instead of 1.5 s).
clear_mission = lazy("gcs.link", "clear_mission")
connect_vehicle = lazy("gcs.signing", "connect_vehicle")  # with --signing-key
download_mission = lazy("gcs.link", "download_mission")
target = lazy("gcs.link", "target")
upload_mission = lazy("gcs.link", "upload_mission")
FileItem = lazy("gcs.missionfile", "FileItem")
check_flyable = lazy("gcs.missionfile", "check_flyable")
MissionFile = lazy("gcs.missionfile", "MissionFile")
make_mission = lazy("gcs.missionfile", "make_mission")
read = lazy("gcs.missionfile", "read")
write = lazy("gcs.missionfile", "write")
make_trajectory = lazy("mavcontract.trajectory", "make_trajectory")


def _trajectories() -> list[str]:
    from mavcontract.trajectory import TRAJECTORIES

    return list(TRAJECTORIES)


def _link_error(text: str) -> Exception:
    from gcs.link import LinkError

    return LinkError(text)


TRAJECTORY_OR_NONE = LazyChoice(lambda: [*_trajectories(), "none"], case_sensitive=False)
#: the AUTO modes ``gcs mode`` switches to (gcs.commands.MODES: PX4's, HOLD for LOITER)
MODE_NAMES = [*(n for n in PX4_MODES if n != "READY"), "HOLD"]


def _interrupt(signum: int, frame: object) -> None:
    """A signal handler: stop as Ctrl-C does."""
    raise KeyboardInterrupt


class _Group(click.Group):
    """The ``gcs`` group; ``signing`` is imported when used (gcs.signing loads pymavlink),
    and listed in ``gcs --help`` by its one-line help."""

    LAZY: dict[str, tuple[str, str]] = {
        "signing": ("gcs.signing", "MAVLink 2 signing keys: make one, install it on the vehicle.")
    }

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted({*super().list_commands(ctx), *self.LAZY})

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        if name in self.LAZY and name not in self.commands:
            import importlib

            self.add_command(getattr(importlib.import_module(self.LAZY[name][0]), name))
        return super().get_command(ctx, name)

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        names = self.list_commands(ctx)
        limit = formatter.width - 6 - max(len(n) for n in names)
        rows = []
        for name in names:
            if name in self.LAZY and name not in self.commands:
                text = self.LAZY[name][1]
                rows.append((name, text if len(text) <= limit else text[: limit - 3] + "..."))
            elif (cmd := self.get_command(ctx, name)) is not None and not cmd.hidden:
                rows.append((name, cmd.get_short_help_str(limit)))
        with formatter.section("Commands"):
            formatter.write_dl(rows)


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="dualswitch-autopilot", prog_name="gcs")
def cli() -> None:
    """Ground station for the virtual autopilot."""


@cli.command()
def trajectories() -> None:
    """List the paper's trajectories and our variants, with durations."""
    for name in _trajectories():
        tr = make_trajectory(name)
        click.echo(f"{name:<6} {tr.duration_s:6.2f} s  {tr.description}")


@cli.command()
@click.option(
    "--fly",
    type=TRAJECTORY_OR_NONE,
    default="none",
    show_default=True,
    help="'none': the vehicle waits on the ground at home for a ground station (arm, "
    "takeoff, mission, land), as PX4's and ArduPilot's SITL do; a trajectory (T1-T4, "
    "BRAKE, T1F...): the autopilot flies it once aligned.",
)
@sitl_options(speed="1")
@click.option(
    "--duration",
    type=click.FloatRange(min=0.0, min_open=True),
    default=None,
    help="Stop after this many sim seconds [default: run until Ctrl-C].",
)
@click.option("--tlog", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Where to record the autopilot's telemetry as a tlog "
              "(default logs/<date>-sitl-<fly>.tlog).")  # fmt: skip
@click.option("--no-tlog", is_flag=True, help="Record no tlog.")
@click.option("--state-dir", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="The autopilot's state directory: parameters, mission and its flight "
              "logs (gcs log list) kept there (default: none, nothing kept).")  # fmt: skip
def sitl(
    fly: str, sitl: SitlOptions, duration: float | None, tlog: Path | None, no_tlog: bool,
    state_dir: Path | None,
) -> None:  # fmt: skip
    """Start the SITL: the vehicle and the autopilot, lockstep over UDP MAVLink.

    The vehicle waits on the ground at home until Ctrl-C (SIGINT or SIGTERM
    stop both processes cleanly), or --duration sim seconds. Streams both
    processes' status lines (switch events included); if one dies (or the
    autopilot ends first) it says which, with its exit code, and exits 1.
    Records what the autopilot sends to ground stations as a tlog (a third
    GCS endpoint of its own), unless --no-tlog.

    \b
    Examples:
      gcs sitl                        # on the ground, real time: connect a ground station
      gcs sitl --fly T2               # the autopilot flies T2 by itself, then hovers
      gcs sitl --fly T3 --speed max --duration 40   # the gust scenario, then stop
      gcs sitl --instance 1           # a second vehicle beside the first (QGC shows both)
    """
    import datetime

    from gcs.sitl import ROLES, Sitl, SitlConfig
    from gcs.tlog import TlogRecorder
    from mavcontract.instances import GCS_PORT, api_port
    from mavcontract.instances import sim_port as instance_port
    from mavcontract.udp import check_free

    instance = sitl.instance or 0
    sim_port = sitl.sim_port
    cfg = SitlConfig(
        fly=fly if fly.lower() == "none" else fly.upper(),
        scenario=sitl.scenario.upper() if sitl.scenario else None, instance=instance,
        sim_port=instance_port(instance) if sim_port is None else sim_port,
        duration_s=math.inf if duration is None else duration, state_dir=state_dir,
        **sitl.config(),
    )  # fmt: skip
    if cfg.sim_port:
        check_free(cfg.sim_port)  # PortInUse: one line, exit 2, before anything starts
    recorder = None
    if not no_tlog:
        stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
        recorder = TlogRecorder(tlog or Path("logs") / f"{stamp}-sitl-{cfg.fly}.tlog").start()
        cfg.gcs = [*cfg.gcs_links, f"udpout:127.0.0.1:{recorder.port}"]
        click.echo(f"gcs: recording the telemetry to {recorder.path}")
    sitl_run = Sitl(cfg)
    code = 0
    signal.signal(signal.SIGTERM, _interrupt)  # SIGTERM stops as Ctrl-C does
    try:
        sitl_run.start()
        keep_off(sitl_run.cpu)  # its telemetry work never delays a step
        click.echo(f"gcs: SITL instance {instance} (system id {sitl_run.system_id}): vehicle on "
                   f"udp 127.0.0.1:{sitl_run.sim_port}")  # fmt: skip
        if cfg.fly == "none":
            until = f" for {duration:g} sim s" if duration is not None else "; Ctrl-C stops"
            click.echo(f"gcs: the vehicle waits on the ground at home{until}")
        click.echo(f"gcs: QGroundControl: the autopilot sends to UDP 127.0.0.1:{GCS_PORT} "
                   "(QGC's default)")  # fmt: skip
        click.echo(f"gcs: MAVSDK: connect with udpin://0.0.0.0:{api_port(instance)}")
        for _name, line in sitl_run.lines(timeout_s=math.inf):  # until one exits
            click.echo(line)
        first = sitl_run.ended[0]
        exit_code = sitl_run.procs[first].poll()
        if first != "sim" or exit_code != 0:  # the vehicle ending its --duration is the end
            other = "autopilot" if first == "sim" else "sim"
            click.echo(f"gcs: {ROLES[first]} exited with code {exit_code}; stopping "
                       f"{ROLES[other]}", err=True)  # fmt: skip
            code = 1
    except KeyboardInterrupt:
        for sig in (signal.SIGINT, signal.SIGTERM):  # a second one does not cut the stop short
            signal.signal(sig, signal.SIG_IGN)
        click.echo("gcs: stopping the SITL")
    finally:
        sitl_run.stop()
        if recorder is not None:
            recorder.stop()
            click.echo(f"gcs: tlog {recorder.path}: {recorder.frames} messages")
    raise SystemExit(code)


@cli.command()
@click.argument("target")
@click.option("--connect", default=None,
              help="Fly an existing vehicle at this pymavlink connection string; default: "
              "start a SITL (vehicle on the ground at home).")  # fmt: skip
@sitl_options(speed="max")
@click.option(
    "--tlog",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Where to record the tlog (default logs/<date>-<target>.tlog).",
)
@click.option("--json", "as_json", is_flag=True, help="Print the summary as one JSON object.")
@click.option(
    "--timeout",
    type=float,
    default=30.0,
    show_default=True,
    help="Seconds the vehicle may stay silent.",
)
@click.option("--api-port", type=click.IntRange(0, 65535), default=None,
              help="UDP port gcs fly listens on [default: 14540+N, or a free one].")  # fmt: skip
@web_options
@SIGNING_KEY
def fly(
    target: str, connect: str | None, sitl: SitlOptions, tlog: Path | None, as_json: bool,
    timeout: float, api_port: int | None, web: bool, web_port: int,
) -> None:  # fmt: skip
    """Fly TARGET (T1-T4, BRAKE, T1F... or a mission file): upload, arm, fly, land, disarm.

    Streams the mission progress and every switch event (on stderr with
    --json); records a tlog; ends with a summary (duration, items, switches,
    max altitude, RMSE against the reference, rotor energy); exits 0 only if
    the whole mission was flown. If a SITL process it started dies, it says
    which (with its exit code), stops the other and exits 1.

    The SITL's home is --home, else the file's planned home (a .plan's, a
    WPL's line 0), else PX4's. With --home a mission planned elsewhere is
    moved there: every position keeps its north/east offset from the file's
    planned home (else from its first position item), relative altitudes
    stay, AMSL ones move with the home's altitude. With --connect, --home
    says where that vehicle's home is; the other SITL options need a SITL.

    \b
    Examples:
      gcs fly T3                       # SITL at max speed, T3's gust on
      gcs fly mission_files/T4.waypoints --speed 1
      gcs fly mission.waypoints --home -35.363261,149.165230,584   # planned elsewhere
      gcs fly T2 --connect udpin:0.0.0.0:14550
      gcs fly T1 --instance 1          # beside another SITL (instance 0)
      gcs fly T3 --web                 # and watch it in the browser
    """
    sample_now()  # the CPU choice measures over this command's own start-up
    import datetime
    import json

    if connect is not None:  # --home moves the mission to where that vehicle's home is
        refuse_with("--connect", allowed=("home",))
    name = target.upper()
    if name in _trajectories():
        plan = make_mission(name)
    elif not Path(target).exists():
        known = ", ".join(_trajectories())
        raise click.BadParameter(f"{target!r} is neither a trajectory ({known}) nor a file",
                                 param_hint="TARGET")  # fmt: skip
    else:
        plan = read(Path(target))  # MissionFileError -> exit 2 before anything starts
        check_flyable(plan, target)
        name = Path(target).stem
    if sitl.home is not None:
        from gcs.relocate import relocate

        plan = relocate(plan, sitl.home)
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    tlog = tlog or Path("logs") / f"{stamp}-{name}.tlog"
    # with --json the JSON is all of stdout; the live lines go to stderr
    say = (lambda text: click.echo(text, err=True)) if as_json else click.echo
    from gcs.web import hold, open_view

    view = open_view(f"gcs fly {name}", web_port, say) if web else None
    hooks = [view.feed] if view is not None else []
    try:
        if connect is not None:
            from gcs.fly import fly_mission

            summary = fly_mission(connect, plan, tlog, timeout, say, 0.0, hooks, signing_key())
        else:
            scenario = sitl.scenario
            scen = scenario.upper() if scenario else (name if name in _trajectories() else "calm")
            own = _OwnSitl(sitl.instance, sitl.sim_port, api_port, fly="none", scenario=scen,
                           **sitl.config(plan.home))  # fmt: skip
            if signing_key_file() is not None:  # the SITL signs with the key we sign with
                own.cfg.autopilot_args += ["--signing-key", str(signing_key_file())]
            what = f"scenario {scen}, seed {sitl.seed}, law {sitl.law_label}; flying {name}"
            with own.running(say, what):
                from gcs.fly import fly_mission  # pymavlink loads while the SITL starts

                summary = fly_mission(own.url, plan, tlog, timeout, say, STARTUP_S, hooks,
                                      signing_key())  # fmt: skip
    except BaseException:
        if view is not None:
            view.stop()
        raise
    if as_json:
        click.echo(json.dumps(summary.as_dict()))
    else:
        from gcs.flightlog import shown

        d = summary.as_dict()
        click.echo(f"{'completed' if summary.completed else 'NOT completed'}: "
                   f"{summary.reached_nav}/{summary.nav_items} navigation items reached "
                   f"({summary.items} items), {summary.switches} switches, "
                   f"{summary.duration_s:.1f} s, max altitude {summary.max_alt_m:.1f} m, "
                   f"RMSE {shown(d['rmse_m'], 'm')}, energy {shown(d['energy_kj'], 'kJ')}; "
                   f"tlog {summary.tlog}")  # fmt: skip
    if view is not None:
        hold(view, say)
    # the tlog is closed and the SITL stopped: the interpreter's teardown (numpy,
    # pymavlink; about 0.1 s) would save nothing more
    exit_now(0 if summary.completed else 1)


@cli.command()
@click.argument("file", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--plot", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Write the flight picture (as `sim run --plot`) to this PNG.")  # fmt: skip
@click.option("--json", "as_json", is_flag=True, help="Print everything as one JSON object.")
@click.option("--what-if", "what_if", default=None, metavar="NAME=VALUE,...",
              help="Re-decide the logged supervisor indices with other thresholds (p_th, "
              "hysteresis, psi_medium, psi_high, warning_rearm_s, or SW_* names).")  # fmt: skip
@web_options
def replay(
    file: Path, plot: Path | None, as_json: bool, what_if: str | None, web: bool, web_port: int
) -> None:
    """Replay a tlog FILE: switch timeline, flight summary, plot, what-if.

    Reads tlogs of ``gcs fly`` and of MAVProxy or QGroundControl (any vehicle:
    what a log lacks is shown as "not in log").

    \b
    Examples:
      gcs replay logs/20261213-080000-T3.tlog
      gcs replay flight.tlog --plot flight.png --json
      gcs replay flight.tlog --what-if P_th=0.5,psi_high=0.7
      gcs replay flight.tlog --web --what-if P_th=0.5   # in the browser, a time slider
    """
    import json

    from gcs.replay import parse_what_if, read_tlog, replay_report

    changes = parse_what_if(what_if) if what_if else None  # WhatIfError -> exit 2 first
    if plot is not None and not plot.resolve().parent.is_dir():
        from gcs.replay import ReplayError

        raise ReplayError(f"cannot write --plot {plot}: no directory {plot.parent}")
    from gcs.web import hold, open_view

    view = open_view(f"gcs replay {file.name}", web_port, click.echo, True) if web else None
    try:
        record = read_tlog(file, view.feed.add if view is not None else None)
        out, lines = replay_report(record, file, plot, changes)
    except BaseException:
        if view is not None:
            view.stop()
        raise
    if as_json:
        click.echo(json.dumps(out))
    else:
        for line in lines:
            click.echo(line)
    if view is not None:
        view.feed.finish()
        if changes is not None:
            view.feed.set_what_if(out["what_if"]["now"], what_if or "")
        hold(view, click.echo)


#: how long a SITL that `gcs fly` started may take to send its first heartbeat: its
#: first start compiles the numba kernels (about 35 s per process here, both at once)
STARTUP_S = 300.0


class _OwnSitl:
    """The SITL a ``gcs`` command starts for itself, on ports no other one uses:
    instance N's (4560+N, 14540+N) when given, else free ones; supervised, so
    the death of either child ends the command at once (exit 1, naming it)."""

    def __init__(self, instance: int | None, sim_port: int | None, api_port: int | None,
                 **cfg: Any) -> None:  # fmt: skip
        from gcs.sitl import SitlConfig
        from mavcontract import instances
        from mavcontract.udp import check_free, free_port

        n = instance or 0
        if sim_port is None:
            sim_port = instances.sim_port(n) if instance is not None else 0
        if api_port is None:
            api_port = instances.api_port(n) if instance is not None else 0
        for port in (sim_port, api_port):
            if port:
                check_free(port)  # PortInUse: one line, exit 2, before anything starts
        api_port = api_port or free_port()
        self.url = f"udpin:127.0.0.1:{api_port}"
        self.cfg = SitlConfig(instance=n, sim_port=sim_port, gcs=[f"udpout:127.0.0.1:{api_port}"],
                              **cfg)  # fmt: skip

    @contextlib.contextmanager
    def running(self, say: Any, what: str) -> Iterator[None]:
        from gcs.sitl import ROLES, ChildExited, Sitl

        def echo(name: str, line: str) -> None:  # a cold start compiling its kernels
            if "compiling" in line:
                say(line)

        sitl_run = Sitl(self.cfg, echo)
        try:
            with sitl_run.supervise():
                sitl_run.start()
                keep_off(sitl_run.cpu)
                say(f"SITL up (instance {self.cfg.instance}, system id {sitl_run.system_id}, "
                    f"vehicle on udp {sitl_run.sim_port}, home {self.cfg.home or 'PX4 default'}, "
                    f"{what})")  # fmt: skip
                yield
        except ChildExited as exc:
            other = "autopilot" if exc.name == "sim" else "sim"
            click.echo(f"gcs: {exc}; stopping {ROLES[other]}", err=True)
            for line in sitl_run.last_lines(exc.name):
                click.echo(f"gcs:   {line}", err=True)
            raise SystemExit(1) from None
        finally:
            sitl_run.stop()


CONNECT = click.option(
    "--connect", default="udpin:0.0.0.0:14550", show_default=True,
    help="pymavlink connection string of the vehicle link.",
)  # fmt: skip
TIMEOUT = click.option("--timeout", type=float, default=10.0, show_default=True,
                       help="Seconds to wait for the vehicle.")  # fmt: skip


@cli.group()
def mission() -> None:
    """Mission files and the vehicle's mission: make, show, upload, download, clear."""


@mission.command("make")
@click.argument("name", type=LazyChoice(_trajectories, case_sensitive=False))
@click.argument("file", type=click.Path(dir_okay=False, path_type=Path))
@click.option(
    "--step",
    type=click.FloatRange(0.05, 10.0),
    default=0.5,
    show_default=True,
    help="Seconds of the reference between waypoints.",
)
def mission_make(name: str, file: Path, step: float) -> None:
    """Write trajectory NAME as a mission FILE (.waypoints: QGC WPL 110; .plan: QGC plan).

    \b
    Example:
      gcs mission make T2 mission_files/T2.waypoints
    """
    m = make_mission(name.upper(), step)
    write(file, m)
    click.echo(f"wrote {file}: {len(m.items)} items ({m.notes[0]})")


@mission.command("show")
@click.argument("file", type=click.Path(dir_okay=False, path_type=Path))
def mission_show(file: Path) -> None:
    """Print the items of a mission FILE."""
    m = read(file)
    for note in m.notes:
        click.echo(f"note: {note}")
    for i, it in enumerate(m.items):
        p = " ".join(f"{v:g}" for v in it.params)
        click.echo(f"{i:4d} cmd {it.command:3d} frame {it.frame} p [{p}] "
                   f"{it.lat:.7f} {it.lon:.7f} {it.alt:.2f}")  # fmt: skip


@mission.command("upload")
@click.argument("file", type=click.Path(dir_okay=False, path_type=Path))
@CONNECT
@TIMEOUT
@SIGNING_KEY
def mission_upload(file: Path, connect: str, timeout: float) -> None:
    """Upload a mission FILE to the vehicle (the file is checked before anything is sent)."""
    m = read(file)
    check_flyable(m, file)  # to clear the vehicle's mission: gcs mission clear
    for note in m.notes:
        click.echo(f"note: {note}")
    conn = connect_vehicle(connect, timeout)
    try:
        upload_mission(conn, m.items, timeout)
    finally:
        conn.close()
    click.echo(f"uploaded {len(m.items)} items")


@mission.command("download")
@click.argument("file", type=click.Path(dir_okay=False, path_type=Path))
@CONNECT
@TIMEOUT
@SIGNING_KEY
def mission_download(file: Path, connect: str, timeout: float) -> None:
    """Download the vehicle's mission into FILE (its home, HOME_POSITION, as the planned
    home: a WPL's line 0, a .plan's plannedHomePosition)."""
    from gcs.link import home_position

    conn = connect_vehicle(connect, timeout)
    try:
        msgs = download_mission(conn, timeout)
        home = home_position(conn, min(timeout, 3.0))  # the file's planned home (WPL line 0)
    finally:
        conn.close()
    items = [FileItem(m.frame, m.command, (m.param1, m.param2, m.param3, m.param4),
                      m.x * 1e-7, m.y * 1e-7, m.z, m.autocontinue) for m in msgs]  # fmt: skip
    write(file, MissionFile(items, home))
    click.echo(f"downloaded {len(items)} items to {file}")


@mission.command("clear")
@CONNECT
@TIMEOUT
@SIGNING_KEY
def mission_clear(connect: str, timeout: float) -> None:
    """Clear the vehicle's mission."""
    conn = connect_vehicle(connect, timeout)
    try:
        clear_mission(conn, timeout)
    finally:
        conn.close()
    click.echo("mission cleared")


# -- parameters, commands, watch, log (the vehicle as a ground station drives it) ----------
@cli.group()
def param() -> None:
    """The vehicle's parameters: list, get, set, save to and load from a file."""


def _param_count(done: int, count: int) -> None:
    if done == count or done % 50 == 0:
        click.echo(f"received {done}/{count} parameters", err=True)


@param.command("list")
@CONNECT
@TIMEOUT
@SIGNING_KEY
def param_list(connect: str, timeout: float) -> None:
    """Print every parameter: NAME VALUE TYPE (the whole list, each index once).

    \b
    Example:
      gcs param list | grep SW_
    """
    from gcs.params import TYPE_NAMES, fetch_all, format_value

    conn = connect_vehicle(connect, timeout)
    try:
        params = fetch_all(conn, timeout, _param_count)
    finally:
        conn.close()
    for p in params:
        click.echo(f"{p.name:<16} {format_value(p.value, p.type):>14}  {TYPE_NAMES[p.type]}")


@param.command("get")
@click.argument("name")
@CONNECT
@TIMEOUT
@SIGNING_KEY
def param_get(name: str, connect: str, timeout: float) -> None:
    """Print the value of parameter NAME.

    \b
    Example:
      gcs param get SW_P_TH
    """
    from gcs.params import format_value, read_param

    conn = connect_vehicle(connect, timeout)
    try:
        p = read_param(conn, name.upper(), timeout)
    finally:
        conn.close()
    click.echo(f"{p.name} {format_value(p.value, p.type)}")


@param.command("set")
@click.argument("name")
@click.argument("value")
@CONNECT
@TIMEOUT
@SIGNING_KEY
def param_set(name: str, value: str, connect: str, timeout: float) -> None:
    """Set parameter NAME to VALUE; exit 1 if the vehicle refuses it (out of range).

    \b
    Example:
      gcs param set SW_P_TH 0.6
    """
    from gcs.params import format_value, parse_value, read_param, set_param

    conn = connect_vehicle(connect, timeout)
    try:
        current = read_param(conn, name.upper(), timeout)
        try:
            wanted = parse_value(value, current)
        except ValueError as exc:
            raise click.BadParameter(str(exc), param_hint="VALUE") from None
        p = set_param(conn, current, wanted, timeout)
    finally:
        conn.close()
    click.echo(f"{p.name} {format_value(current.value, current.type)} -> "
               f"{format_value(p.value, p.type)}")  # fmt: skip


@param.command("save")
@click.argument("file", type=click.Path(dir_okay=False, path_type=Path))
@CONNECT
@TIMEOUT
@SIGNING_KEY
def param_save(file: Path, connect: str, timeout: float) -> None:
    """Save every parameter to FILE (QGroundControl .params format).

    \b
    Example:
      gcs param save vehicle.params
    """
    from gcs.params import fetch_all, write_file

    conn = connect_vehicle(connect, timeout)
    try:
        params = fetch_all(conn, timeout, _param_count)
        system, component = target(conn)
    finally:
        conn.close()
    write_file(file, params, system, component)
    click.echo(f"saved {len(params)} parameters to {file}")


@param.command("load")
@click.argument("file", type=click.Path(dir_okay=False, path_type=Path))
@CONNECT
@TIMEOUT
@SIGNING_KEY
def param_load(file: Path, connect: str, timeout: float) -> None:
    """Set the parameters in FILE (QGC .params, or MAVProxy NAME VALUE lines).

    The whole file is checked against the vehicle's list before anything is
    sent; only values that differ are set. Exit 1 if the vehicle refuses any.

    \b
    Example:
      gcs param load vehicle.params
    """
    from gcs.params import fetch_all, format_value, plan_load, read_file, set_param

    entries = read_file(file)  # a bad file: exit 2 before connecting
    conn = connect_vehicle(connect, timeout)
    refused: list[str] = []
    try:
        changes = plan_load(file, entries, fetch_all(conn, timeout, _param_count))
        for i, (p, value) in enumerate(changes, start=1):
            try:
                set_param(conn, p, value, timeout)
                click.echo(f"[{i}/{len(changes)}] {p.name} {format_value(p.value, p.type)} -> "
                           f"{format_value(value, p.type)}")  # fmt: skip
            except Exception as exc:  # noqa: BLE001 - a LinkError (gcs.link): a refusal
                if type(exc).__name__ != "LinkError":
                    raise
                refused.append(p.name)
                click.echo(f"[{i}/{len(changes)}] {exc}", err=True)
    finally:
        conn.close()
    click.echo(f"loaded {file}: {len(changes) - len(refused)} set, "
               f"{len(entries) - len(changes)} unchanged, {len(refused)} refused")  # fmt: skip
    if refused:
        raise _link_error(f"the vehicle refused {', '.join(refused)}")


def _vehicle_command(connect: str, timeout: float, what: str, run: Any) -> None:
    """Connect, run one command, print its ack and outcome; exit 1 unless it took."""
    conn = connect_vehicle(connect, timeout)
    try:
        outcome = run(conn)
    finally:
        conn.close()
    if not outcome.ok:
        raise _link_error(f"{what}: {outcome.detail}")
    click.echo(f"{what}: {outcome.ack}; {outcome.detail}")


@cli.command()
@CONNECT
@TIMEOUT
@SIGNING_KEY
def arm(connect: str, timeout: float) -> None:
    """Arm the vehicle (it refuses until its estimator is aligned).

    \b
    Example:
      gcs arm && gcs takeoff 5
    """
    from gcs import commands

    _vehicle_command(connect, timeout, "arm", lambda c: commands.arm(c, timeout))


@cli.command()
@click.option("--force", is_flag=True, help="Disarm even in flight (the vehicle falls).")
@CONNECT
@TIMEOUT
@SIGNING_KEY
def disarm(force: bool, connect: str, timeout: float) -> None:
    """Disarm the vehicle (on the ground; --force anywhere).

    \b
    Example:
      gcs disarm
    """
    from gcs import commands

    _vehicle_command(connect, timeout, "disarm", lambda c: commands.disarm(c, force, timeout))


@cli.command()
@click.argument("alt", type=click.FloatRange(min=0.0, min_open=True), required=False)
@CONNECT
@TIMEOUT
@SIGNING_KEY
def takeoff(alt: float | None, connect: str, timeout: float) -> None:
    """Take off to ALT metres above home (default: the vehicle's MIS_TAKEOFF_ALT).

    With ALT, MIS_TAKEOFF_ALT is set first (as MAVSDK does for PX4), so a value
    the vehicle refuses stops here, before the takeoff is sent.

    \b
    Example:
      gcs takeoff 5
    """
    from gcs import commands
    from gcs.params import read_param, set_param

    def run(conn: Any) -> Any:
        if alt is not None:
            set_param(conn, read_param(conn, "MIS_TAKEOFF_ALT", timeout), alt, timeout)
        return commands.takeoff(conn, timeout)

    _vehicle_command(connect, timeout, "takeoff", run)


@cli.command()
@CONNECT
@TIMEOUT
@SIGNING_KEY
def land(connect: str, timeout: float) -> None:
    """Land where the vehicle is.

    \b
    Example:
      gcs land
    """
    from gcs import commands

    _vehicle_command(connect, timeout, "land", lambda c: commands.land(c, timeout))


@cli.command()
@CONNECT
@TIMEOUT
@SIGNING_KEY
def rtl(connect: str, timeout: float) -> None:
    """Return to launch (and land there).

    \b
    Example:
      gcs rtl
    """
    from gcs import commands

    _vehicle_command(connect, timeout, "rtl", lambda c: commands.rtl(c, timeout))


@cli.command(help=f"""Switch to flight mode NAME, confirmed in the HEARTBEAT.

    NAME (any case) is one of the vehicle's PX4 AUTO modes: {", ".join(MODE_NAMES)}.

    \b
    Example:
      gcs mode hold
    """)  # fmt: skip
@click.argument("name", metavar="NAME", type=click.Choice(list(MODE_NAMES), case_sensitive=False))
@CONNECT
@TIMEOUT
@SIGNING_KEY
def mode(name: str, connect: str, timeout: float) -> None:
    from gcs import commands

    what = f"mode {name.upper()}"
    _vehicle_command(connect, timeout, what, lambda c: commands.set_mode(c, name.upper(), timeout))


@cli.command()
@click.option("--duration", type=click.FloatRange(min=0.0), default=None,
              help="Stop after this many seconds (default: until Ctrl-C).")  # fmt: skip
@click.option("--plain", is_flag=True,
              help="Plain lines, a status line a second (automatic off a terminal).")  # fmt: skip
@CONNECT
@TIMEOUT
@SIGNING_KEY
@web_options
def watch(
    duration: float | None, plain: bool, connect: str, timeout: float, web: bool, web_port: int
) -> None:
    """Live telemetry (mode, armed, position, altitude, law, P, Psi, tier) and every
    STATUSTEXT (switch events included) of any vehicle, until Ctrl-C.

    \b
    Examples:
      gcs watch
      gcs watch --plain --duration 30 > flight.txt
      gcs watch --web                  # and in the browser
    """
    from gcs.watch import watch as follow
    from gcs.web import ask_for_track, open_view

    plain = plain or not sys.stdout.isatty()
    view = open_view(f"gcs watch {connect}", web_port, click.echo) if web else None  # port first
    conn = connect_vehicle(connect, timeout)
    if view is not None:
        conn.message_hooks.append(view.feed)
        ask_for_track(conn)
    try:
        follow(conn, duration, timeout, plain, click.echo)
    except KeyboardInterrupt:
        pass
    finally:
        conn.close()
        if view is not None:
            view.stop()


@cli.group()
def log() -> None:
    """Logs: record what the link carries; list and download the vehicle's flight logs."""


@log.command("record")
@click.argument("file", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--duration", type=click.FloatRange(min=0.0), default=None,
              help="Stop after this many seconds (default: until Ctrl-C).")  # fmt: skip
@CONNECT
@TIMEOUT
@SIGNING_KEY
def log_record(file: Path, duration: float | None, connect: str, timeout: float) -> None:
    """Record a tlog FILE of every message the link carries (mavlogdump.py reads it).

    \b
    Example:
      gcs log record flight.tlog --duration 60
    """
    import time

    from gcs.tlog import record

    conn = connect_vehicle(connect, timeout)
    hook, stop = record(conn, file)
    end = time.monotonic() + duration if duration is not None else math.inf
    last_heard = time.monotonic()
    next_report = last_heard + 5.0
    click.echo(f"recording {file} (Ctrl-C to stop)")
    try:
        while time.monotonic() < end:
            m = conn.recv_match(blocking=True, timeout=0.2)
            now = time.monotonic()
            if m is not None:
                last_heard = now
            elif now - last_heard > timeout:
                raise _link_error(f"the vehicle went silent for {timeout:g} s ({file} kept)")
            if now >= next_report:
                next_report = now + 5.0
                click.echo(f"  {hook.frames} messages, {hook.bytes / 1024:.0f} KiB", err=True)
    except KeyboardInterrupt:
        pass
    finally:
        stop()
        conn.close()
    click.echo(f"recorded {hook.frames} messages ({hook.bytes} bytes) to {file}")


@log.command("list")
@CONNECT
@TIMEOUT
@SIGNING_KEY
def log_list(connect: str, timeout: float) -> None:
    """List the vehicle's flight logs: ID, size, start (UTC); one per arming.

    \b
    Example:
      gcs log list
    """
    from gcs.logs import list_logs

    conn = connect_vehicle(connect, timeout)
    try:
        entries = list_logs(conn, timeout)
    finally:
        conn.close()
    if not entries:
        click.echo("no logs")
    for e in entries:
        click.echo(f"{e.id:4d} {e.size:>10d} bytes  {e.when}")


@log.command("download")
@click.argument("log_id", metavar="[ID]", type=click.IntRange(0, 0xFFFF), required=False)
@click.option("--all", "every", is_flag=True, help="Download every log.")
@click.option("-o", "--output", "out_dir", type=click.Path(file_okay=False, path_type=Path),
              default=Path("."), show_default=True,
              help="Directory to write the logs to.")  # fmt: skip
@CONNECT
@TIMEOUT
@SIGNING_KEY
def log_download(
    log_id: int | None, every: bool, out_dir: Path, connect: str, timeout: float
) -> None:
    """Download flight log ID (default: the latest) or --all into DIR, as
    log_<ID>_<UTC start>.tlog; gcs replay reads them. An existing file is never replaced.

    \b
    Examples:
      gcs log download              # the latest
      gcs log download 3 -o logs/
      gcs log download --all -o logs/
    """
    if every and log_id is not None:
        raise click.UsageError("give an ID or --all, not both")
    from tqdm import tqdm

    from gcs.logs import download_log, list_logs, log_file_name

    conn = connect_vehicle(connect, timeout)
    try:
        entries = list_logs(conn, timeout)
        if not entries:
            raise _link_error("the vehicle has no logs")
        ids = [e.id for e in entries]
        if log_id is not None and log_id not in ids:
            raise click.BadParameter(f"no log {log_id}; the vehicle has {ids[0]}-{ids[-1]}",
                                     param_hint="ID")  # fmt: skip
        chosen = entries if every else [entries[ids.index(log_id)] if log_id is not None
                                        else entries[-1]]  # fmt: skip
        paths = [out_dir / log_file_name(e) for e in chosen]
        taken = [p for p in paths if p.exists()]
        if taken:
            raise click.UsageError(f"{taken[0]} exists (remove it or choose -o DIR)")
        for e, path in zip(chosen, paths, strict=True):
            with tqdm(total=e.size, unit="B", unit_scale=True, desc=f"log {e.id}",
                      file=sys.stderr, disable=None, leave=False) as bar:  # fmt: skip
                download_log(conn, e, path, timeout, bar.update)
            click.echo(f"log {e.id}: {e.size} bytes to {path}")
    finally:
        conn.close()


def main(argv: list[str] | None = None) -> int:
    """Entry point: one line and exit code 2 for usage or a bad file, 1 for no vehicle."""
    return run_cli(
        cli,
        "gcs",
        argv,
        usage_errors=(
            "gcs.link:ConnectionStringError",
            "gcs.missionfile:MissionFileError",
            "gcs.params:ParamFileError",
            "gcs.params:UnknownParam",
            "gcs.replay:ReplayError",
            "gcs.replay:WhatIfError",
            "gcs.web:WebError",
            "mavcontract.udp:PortInUse",
        ),  # fmt: skip
        runtime_errors=("gcs.link:LinkError", "gcs.replay:NotInLogError"),
    )


if __name__ == "__main__":
    sys.exit(main())
