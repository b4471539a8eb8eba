"""Flight logic: missions (and, next, modes and failsafes); no I/O."""
