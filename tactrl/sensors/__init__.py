"""Tactile sensor models computed from MuJoCo contact and compliance data."""

from .biotac import APICAL_TUFT, BioTacModel, BioTacParams, BioTacReading, FingertipContacts
from .markers import MARKER_YZ_KEY, binder_displacement_mm
from .gelsight import ContactPatch, GelSightModel, GelSightParams, coulomb_slip, marker_grid_mm
from ._tracking import (
    MarkerTracker, TrackerParams, TrackingError, detect_markers, grid_positions_px, render_markers,
)

__all__ = ["APICAL_TUFT", "BioTacModel", "BioTacParams", "BioTacReading", "ContactPatch", "FingertipContacts",
           "GelSightModel", "GelSightParams", "MARKER_YZ_KEY", "MarkerTracker", "TrackerParams", "TrackingError",
           "binder_displacement_mm", "coulomb_slip", "detect_markers", "grid_positions_px", "marker_grid_mm",
           "render_markers"]
