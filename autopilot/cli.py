"""``autopilot``: the flight controller's command line.

``autopilot presets`` prints every value of a preset with unit, range,
MAVLink name (the ground-station parameters) and source; ``autopilot serve``
is the flight-controller process (HIL lockstep with the vehicle, MAVLink to
ground stations).
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import click

from mavcontract import __version__
from mavcontract.instances import GCS_PORT, api_port, sim_port, system_id
from mavcontract.presets import (
    NOISE_PRESETS,
    PARAMETERS,
    PRESETS,
    Home,
    get_preset,
    source_of,
    spec_of,
)
from mavcontract.process import (
    CPU,
    INSTANCE,
    SPEED,
    HomeType,
    exit_now,
    install_signal_stop,
    law_options,
    run_cli,
    say_if_compiling,
    start_up_begins,
)
from mavcontract.trajectory import TRAJECTORIES
from mavcontract.udp import parse_url


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="autopilot")
def cli() -> None:
    """The virtual flight controller (dual-threshold switched Euler PD / SE(3) law)."""


@cli.command()
@click.option(
    "--preset",
    type=click.Choice(list(PRESETS), case_sensitive=False),
    default="paper",
    show_default=True,
)
@click.option(
    "--params",
    "gcs_only",
    is_flag=True,
    help="Only the ground-station parameters, in PARAM_VALUE index order, with their "
    "MAVLink type and description.",
)
def presets(preset: str, gcs_only: bool) -> None:
    """Print every value of PRESET: unit, range, MAVLink name (ground-station parameters), source.

    \b
    Example:
      autopilot presets --preset tuned
      autopilot presets --params
    """
    p = get_preset(preset.lower())
    if gcs_only:
        click.echo(f"preset {p.name}: {len(PARAMETERS)} ground-station parameters")
        for i, d in enumerate(PARAMETERS):
            value = getattr(getattr(p, d.group), d.field)
            kind = "INT32" if d.integer else "REAL32"
            rng = f"[{d.lo:g}, {d.hi:g}]"
            click.echo(f"{i:>3} {d.name:<16} {kind:<6} {float(value):>10g} {d.unit:<14} "
                       f"{rng:<14} {d.description}")  # fmt: skip
        return
    click.echo(f"preset {p.name} ({len(PARAMETERS)} of its values are ground-station "
               f"parameters: MAVLink name in the fifth column)")  # fmt: skip
    for g in dataclasses.fields(p):
        group = getattr(p, g.name)
        if not dataclasses.is_dataclass(group):
            continue
        click.echo(f"[{type(group).__name__}] {g.name}")
        for f in dataclasses.fields(group):
            meta = spec_of(group, f.name)
            value = getattr(group, f.name)
            shown = str(int(value)) if isinstance(value, int) and not isinstance(value, bool) \
                else str(value)  # fmt: skip
            rng = f"[{meta['min']}, {meta['max']}]"
            click.echo(f"  {f.name:<20} {shown:>10} {meta['unit']:<14} {rng:<16} "
                       f"{meta['param'] or '-':<16} {source_of(p, g.name, f.name)}")  # fmt: skip


@cli.command()
@click.option(
    "--instance",
    type=INSTANCE,
    default=0,
    show_default=True,
    help="SITL instance N (PX4's numbering): MAV_SYS_ID N+1, vehicle on UDP 4560+N, "
    "ground links to 14550 and 14540+N.",
)
@click.option(
    "--sim",
    "sim_url",
    default=None,
    help="Link to the simulated vehicle [default: udpout:127.0.0.1:4560+N].",
)
@click.option(
    "--gcs",
    "gcs_urls",
    multiple=True,
    default=None,
    help="Ground-station links (repeat for several) [default: udpout:127.0.0.1:14550 "
    "and udpout:127.0.0.1:14540+N].",
)
@click.option("--no-gcs", is_flag=True, help="No ground-station links (tests).")
@click.option(
    "--state-dir",
    type=click.Path(file_okay=False, path_type=Path),
    default=None,
    help="Directory where set parameters, the mission and the flight logs (one per arming) "
    "persist (default: none, not kept).",
)
@click.option(
    "--signing-key",
    type=click.Path(dir_okay=False, exists=True, path_type=Path),
    default=None,
    help="Sign and check every ground-station link with this key (gcs signing keygen).",
)
@click.option(
    "--signing-setup-link",
    default=None,
    metavar="URL",
    help="The one --gcs link SETUP_SIGNING (gcs signing setup) is taken from; "
    "from any other it is refused (default: from none).",
)
@click.option(
    "--fly",
    "trajectory",
    default="T2",
    show_default=True,
    type=click.Choice([*TRAJECTORIES, "none"], case_sensitive=False),
    help="Reference flown once the estimator has aligned (auto-arm); 'none': sit on the "
    "ground and fly what a ground station asks (arm, takeoff, missions, land, RTL).",
)
@law_options("switched")
@click.option("--preset", type=click.Choice(list(PRESETS), case_sensitive=False), default="paper",
              show_default=True)  # fmt: skip
@click.option(
    "--noise",
    type=click.Choice(list(NOISE_PRESETS), case_sensitive=False),
    default="mems",
    show_default=True,
    help="The sensor noise the EKF assumes (match the vehicle's).",
)
@click.option(
    "--speed",
    type=SPEED,
    default="1",
    show_default=True,
    help="The vehicle's speed-up (scales the sensor-loss timeout).",
)
@click.option("--home", type=HomeType(), default=None, help="Home LAT,LON,ALT (default PX4's).")
@click.option(
    "--log",
    "log_path",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Write the flight log (.npz) at exit.",
)
@CPU
def serve(
    instance: int, sim_url: str | None, gcs_urls: tuple[str, ...], no_gcs: bool,
    state_dir: Path | None, signing_key: Path | None, signing_setup_link: str | None,
    trajectory: str, law: str,
    euler_law: str | None, geometric_law: str | None, preset: str, noise: str, speed: float,
    home: tuple[float, float, float] | None,
    log_path: Path | None, cpu: int | None,
) -> None:  # fmt: skip
    """The flight-controller process: HIL lockstep with the vehicle, MAVLink to ground stations.

    \b
    Example:
      autopilot serve --fly T2 --law switched
      autopilot serve --fly T2 --law examples.my_law:MyLaw
      autopilot serve --instance 1    # a second vehicle: system id 2, UDP 4561, 14541
    """
    sim_url = sim_url or f"udpout:127.0.0.1:{sim_port(instance)}"
    gcs_urls = gcs_urls or (f"udpout:127.0.0.1:{GCS_PORT}",
                            f"udpout:127.0.0.1:{api_port(instance)}")  # fmt: skip
    start_up_begins()
    from autopilot.serve import AutopilotOptions, serve_autopilot

    for url, hint in [(sim_url, "--sim")] + [(u, "--gcs") for u in gcs_urls]:
        try:
            parse_url(url)
        except ValueError as exc:
            raise click.BadParameter(str(exc), param_hint=hint) from None
    if signing_setup_link is not None and (no_gcs or signing_setup_link not in gcs_urls):
        raise click.BadParameter(f"{signing_setup_link} is not one of the --gcs links",
                                 param_hint="--signing-setup-link")  # fmt: skip
    from autopilot.link.vehicle_signing import SigningError, VehicleSigning

    try:  # the key file, or one kept in the state directory: readable before anything starts
        VehicleSigning(signing_key, state_dir)
    except SigningError as exc:
        raise click.BadParameter(str(exc), param_hint="--signing-key") from None
    from autopilot.lawcli import law_choice

    chosen = law_choice(law, euler_law, geometric_law, get_preset(preset))
    opts = AutopilotOptions(
        preset=get_preset(preset), variant=chosen.variant, custom=chosen.custom,
        trajectory=None if trajectory.lower() == "none" else trajectory.upper(),
        sim=sim_url, gcs=[] if no_gcs else list(gcs_urls),
        home=Home(*home) if home else Home(), noise=noise,
        speed=speed, log_path=log_path, state_dir=state_dir, signing_key=signing_key,
        signing_setup_link=signing_setup_link,
        system_id=system_id(instance), cpu=cpu,
    )  # fmt: skip
    say_if_compiling(lambda text: click.echo(f"autopilot: {text}", err=False),
                     Path(__file__).resolve().parent)  # fmt: skip
    exit_now(serve_autopilot(opts, install_signal_stop()))


def main(argv: list[str] | None = None) -> int:
    """Entry point: usage errors give one line and exit code 2, never a traceback."""
    return run_cli(cli, "autopilot", argv)


if __name__ == "__main__":
    sys.exit(main())
