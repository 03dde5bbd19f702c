"""Tactile sensor models computed from MuJoCo contact and compliance data."""

from .gelsight import GelSightModel, GelSightParams, coulomb_slip, marker_grid_mm

__all__ = ["GelSightModel", "GelSightParams", "coulomb_slip", "marker_grid_mm"]
