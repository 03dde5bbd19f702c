"""Tactile rewards of dissertation §2.4.4–2.4.5 and the tactile representations of §2.4.6."""

from ._adaptation import trace_reward
from ._errors import RepresentationError, RewardError
from ._nominal import (DemoRewardStats, NominalReward, NominalRewardWeights, calibrate_nominal_weights,
                       electrode_shift, nominal_reward, pdc_shift)
from ._representations import (REPRESENTATIONS, TUFT_CHANNELS, ApicalTuftRepresentation, FeatureMoments,
                               PCARepresentation, fit_representation, representation_from_state_dict, tared_features,
                               tuft_features)

__all__ = [
    "REPRESENTATIONS",
    "TUFT_CHANNELS",
    "ApicalTuftRepresentation",
    "DemoRewardStats",
    "FeatureMoments",
    "NominalReward",
    "NominalRewardWeights",
    "PCARepresentation",
    "RepresentationError",
    "RewardError",
    "calibrate_nominal_weights",
    "electrode_shift",
    "fit_representation",
    "nominal_reward",
    "pdc_shift",
    "representation_from_state_dict",
    "tared_features",
    "trace_reward",
    "tuft_features",
]
