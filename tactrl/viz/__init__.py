"""Plots people would rather look at than numbers (saved as PNG under a run's plots/)."""

from ._cable import plot_cable_coverage, plot_marker_fields
from ._learning import (plot_learning_curves, plot_nominal_before_after, plot_paths, plot_reward_boxes,
                        plot_trace_distributions)
from ._models import plot_field_reconstruction, plot_latent_space, plot_open_loop_boxes, plot_training_curves
from ._planning import plot_latent_plans, plot_plan_consistency
from ._page import plot_binder_displacement, plot_tuft_traces

__all__ = ["plot_binder_displacement", "plot_cable_coverage", "plot_marker_fields", "plot_tuft_traces"]
__all__ += ["plot_field_reconstruction", "plot_latent_space", "plot_open_loop_boxes", "plot_training_curves"]
__all__ += ["plot_learning_curves", "plot_nominal_before_after", "plot_paths", "plot_reward_boxes",
            "plot_trace_distributions"]
__all__ += ["plot_latent_plans", "plot_plan_consistency"]
