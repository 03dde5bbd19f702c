"""Tactile sensor models computed from MuJoCo contact and compliance data."""

from .biotac import APICAL_TUFT, BioTacModel, BioTacParams, BioTacReading, FingertipContacts
from .gelsight import GelSightModel, GelSightParams, coulomb_slip, marker_grid_mm

__all__ = ["APICAL_TUFT", "BioTacModel", "BioTacParams", "BioTacReading", "FingertipContacts",
           "GelSightModel", "GelSightParams", "coulomb_slip", "marker_grid_mm"]
from ._tracking import (
    MarkerTracker, TrackerParams, TrackingError, detect_markers, grid_positions_px, render_markers,
)

__all__ += ["MarkerTracker", "TrackerParams", "TrackingError", "detect_markers", "grid_positions_px",
            "render_markers"]
