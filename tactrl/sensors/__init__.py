"""Tactile sensor models computed from MuJoCo contact and compliance data."""

from .biotac import APICAL_TUFT, BioTacModel, BioTacParams, BioTacReading, FingertipContacts
from .markers import MARKER_YZ_KEY, binder_displacement_mm
from .gelsight import GelSightModel, GelSightParams, coulomb_slip, marker_grid_mm

__all__ = ["APICAL_TUFT", "BioTacModel", "BioTacParams", "BioTacReading", "FingertipContacts",
           "GelSightModel", "GelSightParams", "MARKER_YZ_KEY", "binder_displacement_mm", "coulomb_slip",
           "marker_grid_mm"]
