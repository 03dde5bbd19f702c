"""Plots people would rather look at than numbers (saved as PNG under a run's plots/)."""

from ._cable import plot_cable_coverage, plot_marker_fields

__all__ = ["plot_cable_coverage", "plot_marker_fields"]
