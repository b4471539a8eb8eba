"""``gcs``: the ground-station command line.

``gcs sitl`` starts the SITL, ``gcs mission ...`` makes, reads and transfers
mission files, ``gcs trajectories`` lists the references missions are made
from, ``gcs fly`` flies a mission, ``gcs replay`` reads its tlog back;
``gcs param``, ``arm``/``disarm``/``takeoff``/``land``/``rtl``/``mode``, ``watch``
and ``log record`` drive and follow any vehicle.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any

import click

from gcs.commands import MODES as MODE_NAMES
from gcs.link import LinkError, clear_mission, download_mission, target, upload_mission
from gcs.missionfile import (
    FileItem,
    MissionFile,
    MissionFileError,
    check_flyable,
    make_mission,
    read,
    write,
)
from gcs.params import ParamFileError, UnknownParam
from gcs.replay import NotInLogError, ReplayError, WhatIfError
from gcs.signing import SIGNING_KEY, connect_vehicle, signing, signing_key, signing_key_file
from gcs.web import WebError, web_options
from mavcontract import __version__
from mavcontract.presets import NOISE_PRESETS, PRESETS
from mavcontract.process import SEED, SPEED, HomeType, law_options, run_cli
from mavcontract.trajectory import TRAJECTORIES, make_trajectory


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="gcs")
def cli() -> None:
    """Ground station for the virtual autopilot."""


@cli.command()
def trajectories() -> None:
    """List the paper's trajectories and our variants, with durations."""
    for name in TRAJECTORIES:
        tr = make_trajectory(name)
        click.echo(f"{name:<6} {tr.duration_s:6.2f} s  {tr.description}")


def _side_laws(euler_law: str | None, geometric_law: str | None) -> list[str]:
    """The autopilot options that replace a side of the switched pair."""
    out = []
    for flag, spec in (("--euler-law", euler_law), ("--geometric-law", geometric_law)):
        if spec:
            out += [flag, spec]
    return out


@cli.command()
@click.option(
    "--fly",
    type=click.Choice([*TRAJECTORIES, "none"], case_sensitive=False),
    default="T2",
    show_default=True,
    help="Reference the autopilot flies once aligned; 'none': the vehicle waits on the "
    "ground for a ground station (arm, takeoff, mission, land).",
)
@law_options()
@click.option("--preset", type=click.Choice(list(PRESETS)), default="paper", show_default=True)
@click.option(
    "--scenario",
    type=click.Choice(["calm", *TRAJECTORIES], case_sensitive=False),
    default=None,
    help="Disturbances (default: the reference's own; T3 adds the gust).",
)
@click.option("--seed", type=SEED, default=0, show_default=True)
@click.option(
    "--speed", type=SPEED, default="1", show_default=True, help="N times real time, or 'max'."
)
@click.option("--noise", type=click.Choice(list(NOISE_PRESETS)), default="mems", show_default=True)
@click.option("--home", type=HomeType(), default=None, help="Home LAT,LON,ALT (default PX4's).")
@click.option(
    "--sim-port",
    type=click.IntRange(0, 65535),
    default=4560,
    show_default=True,
    help="UDP port of the vehicle (PX4's simulator port; 0 = any free one).",
)
@click.option(
    "--duration",
    type=float,
    default=None,
    help="Sim seconds to run (default: run-in + reference + 2 s).",
)
@click.option("--tlog", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Where to record the autopilot's telemetry as a tlog "
              "(default logs/<date>-sitl-<fly>.tlog).")  # fmt: skip
@click.option("--no-tlog", is_flag=True, help="Record no tlog.")
def sitl(
    fly: str, law: str, euler_law: str | None, geometric_law: str | None, preset: str,
    scenario: str | None, seed: int, speed: float, noise: str,
    home: tuple[float, float, float] | None, sim_port: int, duration: float | None,
    tlog: Path | None, no_tlog: bool,
) -> None:  # fmt: skip
    """Start the SITL: the vehicle and the autopilot, lockstep over UDP MAVLink.

    Streams both processes' status lines (switch events included) and stops
    both on Ctrl-C or when either exits. Records what the autopilot sends to
    ground stations as a tlog (a third GCS endpoint of its own), unless --no-tlog.

    \b
    Examples:
      gcs sitl                        # T2, real time: connect a ground station
      gcs sitl --fly T3 --speed max   # the gust scenario, as fast as it goes
    """
    import datetime

    from gcs.sitl import Sitl, SitlConfig
    from gcs.tlog import TlogRecorder

    cfg = SitlConfig(
        fly=fly if fly.lower() == "none" else fly.upper(), law=law, preset=preset,
        scenario=scenario.upper() if scenario else None,
        seed=seed, speed="max" if math.isinf(speed) else repr(speed), noise=noise,
        sim_port=sim_port, duration_s=duration, home=",".join(map(repr, home)) if home else None,
        autopilot_args=_side_laws(euler_law, geometric_law),
    )  # fmt: skip
    recorder = None
    if not no_tlog:
        stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
        recorder = TlogRecorder(tlog or Path("logs") / f"{stamp}-sitl-{cfg.fly}.tlog").start()
        cfg.gcs = [*cfg.gcs, f"udpout:127.0.0.1:{recorder.port}"]
        click.echo(f"gcs: recording the telemetry to {recorder.path}")
    sitl_run = Sitl(cfg)
    try:
        sitl_run.start()
    except (RuntimeError, TimeoutError) as exc:
        sitl_run.stop()
        if recorder is not None:
            recorder.stop()
        click.echo(f"gcs: error: {exc}", err=True)
        click.echo(sitl_run.text("sim"), err=True)
        raise SystemExit(1) from None
    click.echo(f"gcs: SITL up: vehicle on udp 127.0.0.1:{sitl_run.sim_port}")
    click.echo("gcs: QGroundControl: the autopilot sends to UDP 127.0.0.1:14550 (QGC's default)")
    click.echo("gcs: MAVSDK: connect with udpin://0.0.0.0:14540")
    code = 0
    try:
        while not sitl_run.dead():
            for _name, line in sitl_run.lines(timeout_s=0.5):
                click.echo(line)
        for _name, line in sitl_run.lines(timeout_s=0.2):  # what is left in the pipes
            click.echo(line)
        for name, exit_code in sitl_run.exit_codes().items():
            if exit_code not in (0, None):
                click.echo(f"gcs: the {name} process died (exit code {exit_code})", err=True)
                code = 1
    except KeyboardInterrupt:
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
@click.option(
    "--speed",
    type=SPEED,
    default="max",
    show_default=True,
    help="SITL speed-up (N times real time, or 'max').",
)
@click.option("--seed", type=SEED, default=0, show_default=True, help="SITL sensor-noise seed.")
@click.option(
    "--scenario",
    type=click.Choice(["calm", *TRAJECTORIES], case_sensitive=False),
    default=None,
    help="SITL disturbances (default: the trajectory's, e.g. T3's gust).",
)
@law_options()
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
@web_options
@SIGNING_KEY
def fly(
    target: str, connect: str | None, speed: float, seed: int, scenario: str | None, law: str,
    euler_law: str | None, geometric_law: str | None, tlog: Path | None, as_json: bool,
    timeout: float, web: bool, web_port: int,
) -> None:  # fmt: skip
    """Fly TARGET (T1-T4, BRAKE, T1F... or a mission file): upload, arm, fly, land, disarm.

    Streams the mission progress and every switch event (on stderr with
    --json); records a tlog; ends with a summary (duration, items, switches,
    max altitude, RMSE against the reference, rotor energy); exits 0 only if
    the whole mission was flown.

    \b
    Examples:
      gcs fly T3                       # SITL at max speed, T3's gust on
      gcs fly mission_files/T4.waypoints --speed 1
      gcs fly T2 --connect udpin:0.0.0.0:14550
      gcs fly T3 --web                 # and watch it in the browser
    """
    import datetime
    import json

    from gcs.fly import fly_mission
    from gcs.sitl import Sitl, SitlConfig

    name = target.upper()
    if name in TRAJECTORIES:
        plan = make_mission(name)
    else:
        plan = read(Path(target))  # MissionFileError -> exit 2 before anything starts
        check_flyable(plan, target)
        name = Path(target).stem
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    tlog = tlog or Path("logs") / f"{stamp}-{name}.tlog"
    # with --json the JSON is all of stdout; the live lines go to stderr
    say = (lambda text: click.echo(text, err=True)) if as_json else click.echo
    from gcs.web import hold, open_view

    view = open_view(f"gcs fly {name}", web_port, say) if web else None
    sitl_run = None
    url = connect
    if url is None:
        port = _free_udp_port()
        scen = scenario.upper() if scenario else (name if name in TRAJECTORIES else "calm")
        cfg = SitlConfig(fly="none", law=law, scenario=scen, seed=seed,
                         speed="max" if math.isinf(speed) else repr(speed),
                         gcs=[f"udpout:127.0.0.1:{port}"],
                         autopilot_args=_side_laws(euler_law, geometric_law))  # fmt: skip
        if signing_key_file() is not None:  # the SITL signs with the key we sign with
            cfg.autopilot_args += ["--signing-key", str(signing_key_file())]
        sitl_run = Sitl(cfg)
        sitl_run.start()
        url = f"udpin:127.0.0.1:{port}"
        say(f"SITL up (scenario {scen}, seed {seed}); flying {name}")
    try:
        summary = fly_mission(url, plan, tlog, timeout, say,
                              STARTUP_S if sitl_run is not None else 0.0,
                              [view.feed] if view is not None else [],
                              signing_key())  # fmt: skip
    except BaseException:
        if view is not None:
            view.stop()
        raise
    finally:
        if sitl_run is not None:
            sitl_run.stop()
    if as_json:
        click.echo(json.dumps(summary.as_dict()))
    else:
        from gcs.flightlog import shown

        d = summary.as_dict()
        click.echo(f"{'completed' if summary.completed else 'NOT completed'}: "
                   f"{len(summary.reached)} items reached, {summary.switches} switches, "
                   f"{summary.duration_s:.1f} s, max altitude {summary.max_alt_m:.1f} m, "
                   f"RMSE {shown(d['rmse_m'], 'm')}, energy {shown(d['energy_kj'], 'kJ')}; "
                   f"tlog {summary.tlog}")  # fmt: skip
    if view is not None:
        hold(view, say)
    raise SystemExit(0 if summary.completed else 1)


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


def _free_udp_port() -> int:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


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
@click.argument("name", type=click.Choice(list(TRAJECTORIES), case_sensitive=False))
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
    """Download the vehicle's mission into FILE."""
    conn = connect_vehicle(connect, timeout)
    try:
        msgs = download_mission(conn, timeout)
    finally:
        conn.close()
    items = [FileItem(m.frame, m.command, (m.param1, m.param2, m.param3, m.param4),
                      m.x * 1e-7, m.y * 1e-7, m.z, m.autocontinue) for m in msgs]  # fmt: skip
    write(file, MissionFile(items))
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
            except LinkError as exc:
                refused.append(p.name)
                click.echo(f"[{i}/{len(changes)}] {exc}", err=True)
    finally:
        conn.close()
    click.echo(f"loaded {file}: {len(changes) - len(refused)} set, "
               f"{len(entries) - len(changes)} unchanged, {len(refused)} refused")  # fmt: skip
    if refused:
        raise LinkError(f"the vehicle refused {', '.join(refused)}")


def _vehicle_command(connect: str, timeout: float, what: str, run: Any) -> None:
    """Connect, run one command, print its ack and outcome; exit 1 unless it took."""
    conn = connect_vehicle(connect, timeout)
    try:
        outcome = run(conn)
    finally:
        conn.close()
    if not outcome.ok:
        raise LinkError(f"{what}: {outcome.detail}")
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
    """tlogs: record what the link carries."""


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
                raise LinkError(f"the vehicle went silent for {timeout:g} s ({file} kept)")
            if now >= next_report:
                next_report = now + 5.0
                click.echo(f"  {hook.frames} messages, {hook.bytes / 1024:.0f} KiB", err=True)
    except KeyboardInterrupt:
        pass
    finally:
        stop()
        conn.close()
    click.echo(f"recorded {hook.frames} messages ({hook.bytes} bytes) to {file}")


cli.add_command(signing)


def main(argv: list[str] | None = None) -> int:
    """Entry point: one line and exit code 2 for usage or a bad file, 1 for no vehicle."""
    return run_cli(
        cli,
        "gcs",
        argv,
        usage_errors=(
            MissionFileError,
            ParamFileError,
            UnknownParam,
            ReplayError,
            WhatIfError,
            WebError,
        ),
        runtime_errors=(LinkError, NotInLogError),
    )


if __name__ == "__main__":
    sys.exit(main())
