"""Scene input: the YAML scene file validated into typed specs, and the camera trajectories."""
