"""UAV agents: simulated and replayed vehicles that publish frames and telemetry."""
