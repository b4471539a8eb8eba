"""State estimation: the error-state EKF and its alignment (no I/O)."""
