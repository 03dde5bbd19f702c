"""Plots people would rather look at than numbers (saved as PNG under a run's plots/)."""

from ._cable import plot_cable_coverage, plot_marker_fields
from ._models import plot_field_reconstruction, plot_latent_space, plot_learning_curves, plot_open_loop_boxes
from ._page import plot_binder_displacement, plot_tuft_traces

__all__ = ["plot_binder_displacement", "plot_cable_coverage", "plot_marker_fields", "plot_tuft_traces"]
__all__ += ["plot_field_reconstruction", "plot_latent_space", "plot_learning_curves", "plot_open_loop_boxes"]
