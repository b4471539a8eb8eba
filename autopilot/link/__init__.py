"""MAVLink links of the autopilot: transport, HIL contract, (next) the GCS link."""
