"""The papers' experiments as commands that write reports."""
