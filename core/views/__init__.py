"""core.views."""
