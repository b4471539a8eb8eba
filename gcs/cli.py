"""``gcs``: the ground-station command line.

``gcs sitl`` starts the SITL, ``gcs mission ...`` makes, reads and transfers
mission files, ``gcs trajectories`` lists the references missions are made
from. (Flying a mission, tlogs and replay come next.)
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import click

from autopilot import __version__
from autopilot.link.process import SPEED, HomeType, run_cli
from autopilot.params import NOISE_PRESETS, PRESETS
from autopilot.supervisor import Variant
from autopilot.trajectory import TRAJECTORIES, make_trajectory
from gcs.link import LinkError, clear_mission, download_mission, upload_mission
from gcs.link import connect as connect_vehicle
from gcs.missionfile import FileItem, MissionFile, MissionFileError, make_mission, read, write
from gcs.signing import signing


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


@cli.command()
@click.option(
    "--fly",
    type=click.Choice([*TRAJECTORIES, "none"], case_sensitive=False),
    default="T2",
    show_default=True,
    help="Reference the autopilot flies once aligned; 'none': the vehicle waits on the "
    "ground for a ground station (arm, takeoff, mission, land).",
)
@click.option(
    "--law", type=click.Choice([v.value for v in Variant]), default="switched", show_default=True
)
@click.option("--preset", type=click.Choice(list(PRESETS)), default="paper", show_default=True)
@click.option(
    "--scenario",
    type=click.Choice(["calm", *TRAJECTORIES], case_sensitive=False),
    default=None,
    help="Disturbances (default: the reference's own; T3 adds the gust).",
)
@click.option("--seed", type=int, default=0, show_default=True)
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
def sitl(
    fly: str, law: str, preset: str, scenario: str | None, seed: int, speed: float, noise: str,
    home: tuple[float, float, float] | None, sim_port: int, duration: float | None,
) -> None:  # fmt: skip
    """Start the SITL: the vehicle and the autopilot, lockstep over UDP MAVLink.

    Streams both processes' status lines (switch events included) and stops
    both on Ctrl-C or when either exits.

    \b
    Examples:
      gcs sitl                        # T2, real time: connect a ground station
      gcs sitl --fly T3 --speed max   # the gust scenario, as fast as it goes
    """
    from gcs.sitl import Sitl, SitlConfig

    cfg = SitlConfig(
        fly=fly if fly.lower() == "none" else fly.upper(), law=law, preset=preset,
        scenario=scenario.upper() if scenario else None,
        seed=seed, speed="max" if math.isinf(speed) else repr(speed), noise=noise,
        sim_port=sim_port, duration_s=duration, home=",".join(map(repr, home)) if home else None,
    )  # fmt: skip
    sitl_run = Sitl(cfg)
    try:
        sitl_run.start()
    except (RuntimeError, TimeoutError) as exc:
        sitl_run.stop()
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
@click.option("--seed", type=int, default=0, show_default=True, help="SITL sensor-noise seed.")
@click.option(
    "--scenario",
    type=click.Choice(["calm", *TRAJECTORIES], case_sensitive=False),
    default=None,
    help="SITL disturbances (default: the trajectory's, e.g. T3's gust).",
)
@click.option(
    "--law", type=click.Choice([v.value for v in Variant]), default="switched", show_default=True
)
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
def fly(
    target: str, connect: str | None, speed: float, seed: int, scenario: str | None, law: str,
    tlog: Path | None, as_json: bool, timeout: float,
) -> None:  # fmt: skip
    """Fly TARGET (T1-T4, BRAKE, T1F... or a mission file): upload, arm, fly, land, disarm.

    Streams the mission progress and every switch event; records a tlog;
    exits 0 only if the whole mission was flown.

    \b
    Examples:
      gcs fly T3                       # SITL at max speed, T3's gust on
      gcs fly mission_files/T4.waypoints --speed 1
      gcs fly T2 --connect udpin:0.0.0.0:14550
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
        name = Path(target).stem
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    tlog = tlog or Path("logs") / f"{stamp}-{name}.tlog"
    say = (lambda _text: None) if as_json else click.echo
    sitl_run = None
    url = connect
    if url is None:
        port = _free_udp_port()
        scen = scenario.upper() if scenario else (name if name in TRAJECTORIES else "calm")
        cfg = SitlConfig(fly="none", law=law, scenario=scen, seed=seed,
                         speed="max" if math.isinf(speed) else repr(speed),
                         gcs=[f"udpout:127.0.0.1:{port}"])  # fmt: skip
        sitl_run = Sitl(cfg)
        sitl_run.start()
        url = f"udpin:127.0.0.1:{port}"
        say(f"SITL up (scenario {scen}, seed {seed}); flying {name}")
    try:
        summary = fly_mission(url, plan, tlog, timeout, say)
    finally:
        if sitl_run is not None:
            sitl_run.stop()
    if as_json:
        click.echo(json.dumps(summary.as_dict()))
    else:
        click.echo(f"{'completed' if summary.completed else 'NOT completed'}: "
                   f"{len(summary.reached)} items reached, {summary.switches} switches, "
                   f"{summary.duration_s:.1f} s, max altitude {summary.max_alt_m:.1f} m; "
                   f"tlog {summary.tlog}")  # fmt: skip
    raise SystemExit(0 if summary.completed else 1)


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
def mission_upload(file: Path, connect: str, timeout: float) -> None:
    """Upload a mission FILE to the vehicle (the file is checked before anything is sent)."""
    m = read(file)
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
def mission_clear(connect: str, timeout: float) -> None:
    """Clear the vehicle's mission."""
    conn = connect_vehicle(connect, timeout)
    try:
        clear_mission(conn, timeout)
    finally:
        conn.close()
    click.echo("mission cleared")


cli.add_command(signing)


def main(argv: list[str] | None = None) -> int:
    """Entry point: one line and exit code 2 for usage or a bad file, 1 for no vehicle."""
    return run_cli(cli, "gcs", argv, usage_errors=(MissionFileError,), runtime_errors=(LinkError,))


if __name__ == "__main__":
    sys.exit(main())
