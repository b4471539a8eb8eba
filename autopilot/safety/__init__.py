"""Pre-arm checks and failsafes: plain tables and classes, no I/O."""
