"""core.sim."""
