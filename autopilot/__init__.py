"""The flight controller: presets, control laws, supervisor, trajectories (no I/O here)."""

__version__ = "0.1.0"
