"""Control laws, their shared types and the mixer (no I/O)."""
