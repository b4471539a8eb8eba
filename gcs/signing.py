"""``gcs signing``: make a MAVLink 2 signing key and install it on a vehicle.

``keygen FILE`` writes 32 random bytes as 64 hex digits, readable by the owner
only. ``setup FILE`` sends SETUP_SIGNING with that key and the time stamp of
now, then checks the vehicle answers a request signed with it. A vehicle that
already signs accepts a new key only from a SETUP_SIGNING signed with its
current key (``--current-key``). The key is never printed: only its
fingerprint. The vehicle takes SETUP_SIGNING only on the link it was told
(``autopilot serve --signing-setup-link``).

:data:`SIGNING_KEY` is the ``--signing-key FILE`` option of every ``gcs``
command that talks to a vehicle; such a command connects with
:func:`connect_vehicle`, which signs with that key.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import click

from mavcontract.signing import SigningError, fingerprint, now_timestamp, read_key, write_key

__all__ = ["SIGNING_KEY", "connect_vehicle", "signing", "signing_key", "signing_key_file"]

TRIES = 3
KEY_FILE = click.Path(dir_okay=False, path_type=Path)


def _key(path: Path) -> bytes:
    try:
        return read_key(path)
    except SigningError as exc:
        raise click.UsageError(str(exc)) from None


_META = "gcs.signing_key"  # click context: (file, key) of --signing-key


def _store_key(ctx: click.Context, _param: click.Parameter, value: Path | None) -> None:
    if value is not None:
        try:
            ctx.meta[_META] = (value, read_key(value))
        except SigningError as exc:
            raise click.BadParameter(str(exc), param_hint="--signing-key") from None


#: ``--signing-key FILE`` for a command that talks to a vehicle (read by connect_vehicle)
SIGNING_KEY = click.option(
    "--signing-key", type=click.Path(dir_okay=False, exists=True, path_type=Path),
    default=None, expose_value=False, callback=_store_key,
    help="MAVLink 2 signing: sign with this key (gcs signing keygen); the vehicle must sign "
    "with it too.",
)  # fmt: skip


def _given() -> tuple[Path, bytes] | None:
    ctx = click.get_current_context(silent=True)
    return None if ctx is None else ctx.meta.get(_META)


def signing_key_file() -> Path | None:
    """The ``--signing-key`` FILE of the command being run (None: not given)."""
    given = _given()
    return None if given is None else given[0]


def signing_key() -> bytes | None:
    """The key in the ``--signing-key`` FILE of the command being run (None: not given)."""
    given = _given()
    return None if given is None else given[1]


def connect_vehicle(url: str, timeout_s: float, on_wait: Any = None) -> Any:
    """:func:`gcs.link.connect` with the ``--signing-key`` of the command being run."""
    from gcs.link import connect  # pymavlink: only for a command that talks (gcs --help is fast)

    return connect(url, timeout_s, on_wait, signing_key())


@click.group()
def signing() -> None:
    """MAVLink 2 signing keys: make one, install it on the vehicle."""


@signing.command("keygen")
@click.argument("file", type=KEY_FILE)
@click.option("--force", is_flag=True, help="Replace FILE if it exists.")
def keygen(file: Path, force: bool) -> None:
    """Write a new random signing key to FILE (owner-only).

    \b
    Example:
      gcs signing keygen ~/.config/dualswitch/vehicle.key
    """
    if file.exists() and not force:
        raise click.UsageError(f"{file} exists (--force replaces it)")
    key = write_key(file)
    click.echo(f"wrote signing key {fingerprint(key)} to {file}")


def _answers_signed(conn: Any, timeout_s: float) -> bool:
    """A signed request gets a signed COMMAND_ACK (pymavlink checks its signature)."""
    from pymavlink.mavutil import mavlink as M  # noqa: N812

    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        version = M.MAVLINK_MSG_ID_AUTOPILOT_VERSION
        conn.mav.command_long_send(conn.target_system, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, version,
                                   0, 0, 0, 0, 0, 0)  # fmt: skip
        ack = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=1.0)
        if ack is not None and ack.get_signed():
            return True
    return False


@signing.command("setup")
@click.argument("file", type=KEY_FILE)
@click.option("--connect", "url", default="udpin:0.0.0.0:14550", show_default=True,
              help="pymavlink connection string of the vehicle link (its signing setup "
              "link).")  # fmt: skip
@click.option("--current-key", type=KEY_FILE, default=None,
              help="The key the vehicle signs with now (to change it).")  # fmt: skip
@click.option("--timeout", type=float, default=10.0, show_default=True,
              help="Seconds to wait for the vehicle.")  # fmt: skip
def setup(file: Path, url: str, current_key: Path | None, timeout: float) -> None:
    """Install the signing key in FILE on the vehicle (SETUP_SIGNING), then check it.

    \b
    Examples:
      gcs signing setup vehicle.key --connect udpin:0.0.0.0:14550
      gcs signing setup new.key --current-key vehicle.key
    """
    from gcs.link import LinkError, connect, sign

    key = _key(file)
    old = _key(current_key) if current_key is not None else None
    conn = connect(url, timeout, key=old, key_hint="--current-key FILE")
    try:
        for _ in range(TRIES):
            if old is not None:
                sign(conn, old)
            else:
                conn.disable_signing()
            conn.mav.setup_signing_send(conn.target_system, 1, list(key), now_timestamp())
            sign(conn, key)
            if _answers_signed(conn, 2.0):
                click.echo(f"signing on: the vehicle answers requests signed with key "
                           f"{fingerprint(key)}")  # fmt: skip
                return
        raise LinkError("the vehicle does not answer signed requests: key not installed "
                        "(is this its --signing-setup-link? does it sign already? give "
                        "--current-key)")  # fmt: skip
    finally:
        conn.close()
