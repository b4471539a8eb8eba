"""``gcs``: the ground-station command line.

Today: ``gcs trajectories`` lists the references that missions are made
from. Mission upload, flying and replay over MAVLink come with the GCS work.
"""

from __future__ import annotations

import sys

import click

from autopilot import __version__
from autopilot.trajectory import TRAJECTORIES, make_trajectory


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


def main(argv: list[str] | None = None) -> int:
    """Entry point: usage errors give one line and exit code 2."""
    try:
        cli.main(args=argv, prog_name="gcs", standalone_mode=False)
    except click.UsageError as exc:
        click.echo(f"gcs: error: {exc.format_message()}", err=True)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
