"""core.perception."""
