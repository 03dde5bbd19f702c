"""Tactile sensor models computed from MuJoCo contact and compliance data."""

from .biotac import APICAL_TUFT, BioTacModel, BioTacParams, BioTacReading, FingertipContacts
from .gelsight import ContactPatch, GelSightModel, GelSightParams, coulomb_slip, marker_grid_mm

__all__ = ["APICAL_TUFT", "BioTacModel", "BioTacParams", "BioTacReading", "ContactPatch", "FingertipContacts",
           "GelSightModel", "GelSightParams", "coulomb_slip", "marker_grid_mm"]
