"""The flight controller: control laws, supervisor, estimator, flight modes (no I/O here)."""

from mavcontract import __version__

__all__ = ["__version__"]
