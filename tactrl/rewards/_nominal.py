"""The nominal-learning reward of dissertation §2.4.4 (eq. 2.15–2.20): touch and binder movement, all penalties.

Legend (symbol -> code), per rollout of n BioTac samples i at the sampling rate phi (100 Hz), fingers d = 1, 2:

    R(tau) = R_Pdc + R_E + R_markers                                         eq. 2.15   ``NominalReward.total``
    R_Pdc = -alpha (Gamma_1 + Gamma_2)^2                                     eq. 2.16   ``.pdc``, alpha -> ``alpha``
    Gamma_d = max_i | (P_dc^{i+1} - P_dc^i) / phi |                          eq. 2.17   ``.gamma [.., 2]``
    R_E = -sigma (Lambda_1 + Lambda_2)^2                                     eq. 2.18   ``.electrode``, sigma -> ``sigma``
    Lambda_d = max_i 1 / (19 phi) sum_{j=1}^{19} |E_j^{i+1} - E_j^i|         eq. 2.19   ``.lam [.., 2]``
    R_markers = -lambda D_markers                                            eq. 2.20   ``.markers``, lambda -> ``lam``
    D_markers: :func:`tactrl.sensors.binder_displacement_mm` (the world's one definition: the y–z distance the
    three binder markers travelled, summed over markers and 100 Hz steps, mm)

Units: P_dc and E_j in BioTac counts (12-bit), phi in Hz, so Gamma and Lambda are counts / Hz as eq. 2.17/2.19
are printed (the per-sample shift divided by the rate); D_markers in mm (the unit of table 2.1). alpha, sigma, lambda are positive magnitudes; the minus signs are in the equations (§2.5.2
prints them as -0.0075, -2.5, ...).

Calibration (why the defaults are not §2.5.2's numbers). With the paper's alpha = 0.0075, lambda = 2.5 and
sigma = 0.0125 (large) / 0.05 (small), the simulated BioTac's counts make the tactile terms sum to <= 0.2 on
every demonstration family of the page world (20-sheet stack) while the marker term is 44–670 (D in mm) — the
reverse of what §2.5.2 says ("the improvement in the tactile reward components play a major role", the
binder's "negative effects ... are dwarfed by the significant improvements in the tactile reward components").
The paper's weights were tuned to its sensors' counts; ours are re-derived from measured demonstration
statistics (:func:`calibrate_nominal_weights`, ``tools/calibrate_flip_reward.py``) so the terms stand in the
text's proportions:

1. per page size, alpha and sigma make the P_dc and electrode terms of the *warping* demonstrations (the
   demonstration learning starts from, §2.4.4) each -1 on average: the two tactile channels weigh alike, and
   the per-page normalisation is what §2.5.2 did by hand when it raised sigma for the small page "to
   compensate for the fact that smaller tactile signal spikes result from the snapping of smaller pages";
2. lambda makes the largest binder displacement any demonstration family produces on that page (the mean of
   the *aggressive* family, the one that drags the binder) cost ``marker_share`` (0.25) of the warping
   demonstrations' tactile penalty: "considered but not heavily weighted" — removing the warping spikes is
   worth more than four such drags.

The calibrated numbers live in ``conf/reward/nominal.yaml`` with the measured statistics in a comment.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from ..sensors import binder_displacement_mm
from ._errors import RewardError

N_ELECTRODES = 19


@dataclass
class NominalRewardWeights:
    """alpha (eq. 2.16), sigma (eq. 2.18), lambda (eq. 2.20) as positive magnitudes, and the BioTac rate phi."""

    alpha: float
    sigma: float
    lam: float
    phi_hz: float = 100.0  # §2.4.3: BioTac P_dc and electrodes at 100 Hz

    def __post_init__(self) -> None:
        for name in ("alpha", "sigma", "lam", "phi_hz"):
            v = float(getattr(self, name))
            if not (np.isfinite(v) and v >= 0):
                raise RewardError(f"NominalRewardWeights.{name} must be finite and >= 0, got {v!r}", name)
        if not float(self.phi_hz) > 0:
            raise RewardError(f"NominalRewardWeights.phi_hz must be > 0, got {self.phi_hz!r}", "phi_hz")


@dataclass
class NominalReward:
    """Eq. 2.15 and its parts for ``[...]`` rollouts (float64 arrays): total, pdc, electrode, markers ``[...]``;
    gamma, lam ``[..., 2]`` (counts / Hz); binder_mm ``[...]`` (mm)."""

    total: np.ndarray
    pdc: np.ndarray
    electrode: np.ndarray
    markers: np.ndarray
    gamma: np.ndarray
    lam: np.ndarray
    binder_mm: np.ndarray


def _array(x, name: str) -> np.ndarray:
    a = np.asarray(x.detach().cpu() if isinstance(x, torch.Tensor) else x, dtype=np.float64)
    if not np.isfinite(a).all():
        raise RewardError(f"{name} must be finite (a rollout whose physics went unstable has NaN state)", name)
    return a


def pdc_shift(pdc: np.ndarray | torch.Tensor, phi_hz: float = 100.0) -> np.ndarray:
    """Gamma_d of eq. 2.17: ``pdc [..., n, 2]`` (counts) -> ``[..., 2]`` (counts / Hz)."""
    p = _array(pdc, "pdc")
    if p.ndim < 2 or p.shape[-1] != 2 or p.shape[-2] < 2:
        raise RewardError(f"pdc must be [..., n >= 2, 2] (samples, fingers), got {list(p.shape)}", "pdc")
    return np.abs(np.diff(p, axis=-2) / float(phi_hz)).max(axis=-2)


def electrode_shift(electrodes: np.ndarray | torch.Tensor, phi_hz: float = 100.0) -> np.ndarray:
    """Lambda_d of eq. 2.19: ``electrodes [..., n, 2, 19]`` (counts) -> ``[..., 2]`` (counts / Hz)."""
    e = _array(electrodes, "electrodes")
    if e.ndim < 3 or e.shape[-2:] != (2, N_ELECTRODES) or e.shape[-3] < 2:
        raise RewardError(f"electrodes must be [..., n >= 2, 2, {N_ELECTRODES}] (samples, fingers, electrodes), "
                          f"got {list(e.shape)}", "electrodes")
    return (np.abs(np.diff(e, axis=-3)).sum(axis=-1) / (N_ELECTRODES * float(phi_hz))).max(axis=-2)


def _marker_track(binder_yz_m) -> np.ndarray:
    x = np.asarray(binder_yz_m.detach().cpu() if isinstance(binder_yz_m, torch.Tensor) else binder_yz_m,
                   dtype=np.float64)
    if x.ndim < 3 or x.shape[-1] != 2 or x.shape[-3] < 2:
        raise RewardError(f"binder_yz must be [..., n >= 2, markers, 2] (y, z in m), got {list(x.shape)}", "binder_yz")
    return x


def nominal_reward(pdc, electrodes, binder_yz_m, weights: NominalRewardWeights) -> NominalReward:
    """Eq. 2.15–2.20 for rollouts: ``pdc [..., n, 2]``, ``electrodes [..., n, 2, 19]`` (counts) and the binder
    markers' y–z track ``binder_yz_m [..., n, 3, 2]`` (m; ``("state","binder_marker_yz")``)."""
    gamma = pdc_shift(pdc, weights.phi_hz)
    lam = electrode_shift(electrodes, weights.phi_hz)
    d = np.asarray(binder_displacement_mm(_marker_track(binder_yz_m)), dtype=np.float64)
    r_p = -float(weights.alpha) * gamma.sum(axis=-1) ** 2
    r_e = -float(weights.sigma) * lam.sum(axis=-1) ** 2
    r_m = -float(weights.lam) * d
    return NominalReward(total=r_p + r_e + r_m, pdc=r_p, electrode=r_e, markers=r_m, gamma=gamma, lam=lam,
                         binder_mm=d)


@dataclass
class DemoRewardStats:
    """What calibration needs from one family's rollouts on one page: per rollout (Gamma_1 + Gamma_2)^2,
    (Lambda_1 + Lambda_2)^2 and D (mm), ``[R]`` each."""

    gamma_sq: np.ndarray
    lam_sq: np.ndarray
    binder_mm: np.ndarray

    @classmethod
    def from_traces(cls, pdc, electrodes, binder_yz_m, phi_hz: float = 100.0) -> "DemoRewardStats":
        return cls(gamma_sq=pdc_shift(pdc, phi_hz).sum(-1) ** 2, lam_sq=electrode_shift(electrodes, phi_hz).sum(-1) ** 2,
                   binder_mm=np.asarray(binder_displacement_mm(_marker_track(binder_yz_m)), dtype=np.float64))


def calibrate_nominal_weights(warping: DemoRewardStats, aggressive: DemoRewardStats, phi_hz: float = 100.0,
                              tactile_term: float = 1.0, marker_share: float = 0.25) -> NominalRewardWeights:
    """alpha, sigma, lambda from demonstration statistics of one page size (see the module docstring):

    alpha = tactile_term / mean(warping (Gamma_1 + Gamma_2)^2),  sigma = tactile_term / mean(warping (Lambda_1 +
    Lambda_2)^2),  lambda = marker_share * 2 tactile_term / mean(aggressive D).
    """
    if not (tactile_term > 0 and marker_share > 0):
        raise RewardError(f"tactile_term and marker_share must be > 0, got {tactile_term}, {marker_share}",
                          "calibration")
    g, l_, d = float(np.mean(warping.gamma_sq)), float(np.mean(warping.lam_sq)), float(np.mean(aggressive.binder_mm))
    if not (g > 0 and l_ > 0 and d > 0):
        raise RewardError(f"calibration needs non-zero statistics, got mean Gamma^2 {g}, Lambda^2 {l_}, D {d} mm",
                          "calibration")
    return NominalRewardWeights(alpha=tactile_term / g, sigma=tactile_term / l_, lam=marker_share * 2 * tactile_term / d,
                                phi_hz=phi_hz)
