"""Workflows: the run directory and manifest, its steps, interruption."""
