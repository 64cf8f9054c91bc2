"""Analyses on top of the diagram: stability (and, to come, timing and frequency)."""
