"""Perceptual coupling of a DMP to touch (dissertation §2.4.5, eq. 2.21; Kober et al. 2008's perceptual
coupling, "associative skill memories").

Legend (symbol -> code), per joint j, sensing channel c = 1..m, coupling kernel k = 1..n:

    fhat_j(s) = f_j(s) + sum_c sum_k what_{jck} Phi_k(s) (S_nom^c(s) - S_cur^c(s)) s                 eq. 2.21

what_{jck} -> ``weights[j, c, k]``; Phi_k(s) = exp(-(s - c_k)^2 / h_k) -> the coupling kernels, n = 3 with
centres c_k and widths h_k shared by all joints (§2.4.5); S_nom(s) -> the nominal traces indexed by phase
(:class:`NominalTraces`), S_cur -> the representation of the touch felt now; s -> the DMP's phase (eq. 2.5).

Eq. 2.21 prints the kernel as exp(+(s - c_k)^2 / h_k), which grows without bound away from its centre and is no
kernel at all; it is read here as the Gaussian kernel of eq. 2.3, exp(-(s - c_k)^2 / h_k), that the text calls
it ("a mixture of Gaussians"). As in eq. 2.2 the kernels here are the plain Gaussians of eq. 2.3 (no
normalisation by their sum — eq. 2.21 has none), and the term carries the factor s, so it vanishes when the
phase ends. fhat replaces f in eq. 2.1 (the gate v multiplies both). The coupling uses the touch of the
current 100 Hz sample and holds the term over the control step (the DMP's sub-steps); it is zero whenever the
current traces equal the nominal ones, so a zero-weight or perfectly matched coupling leaves the nominal DMP
unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._dmp import DMPError, gaussian_kernels, kernel_grid


@dataclass
class CouplingParams:
    """The coupling's kernels: ``n_kernels`` (§2.5.3: three) evenly over the phase, h = width_scale * spacing^2."""

    n_kernels: int = 3  # §2.5.3: "the number of Gaussian basis functions in the perceptual coupling term is three"
    width_scale: float = 1.0

    def __post_init__(self) -> None:
        if int(self.n_kernels) < 1:
            raise ValueError(f"CouplingParams.n_kernels must be >= 1, got {self.n_kernels}")
        if not float(self.width_scale) > 0:
            raise ValueError(f"CouplingParams.width_scale must be > 0, got {self.width_scale}")

    @property
    def centres(self) -> np.ndarray:
        return kernel_grid(int(self.n_kernels), float(self.width_scale))[0]

    @property
    def widths(self) -> np.ndarray:
        return kernel_grid(int(self.n_kernels), float(self.width_scale))[1]


class NominalTraces:
    """S_nom(s): the nominal traces ``[T, C]`` sampled at phases ``phase [T]`` (non-increasing, in [0, 1]),
    looked up by phase (linear between samples; s = 0 gives the first sample at s = 0)."""

    def __init__(self, traces: np.ndarray, phase: np.ndarray) -> None:
        x = np.asarray(traces, dtype=np.float64)
        s = np.asarray(phase, dtype=np.float64)
        if x.ndim != 2 or s.shape != (x.shape[0],) or x.shape[0] < 2:
            raise DMPError(f"nominal traces must be [T >= 2, C] with phases [T], got {list(x.shape)} and {list(s.shape)}")
        if not (np.isfinite(x).all() and np.isfinite(s).all()) or np.any(np.diff(s) > 1e-12) or s.min() < 0 or s.max() > 1:
            raise DMPError("nominal traces must be finite, their phases non-increasing in [0, 1]")
        self.traces, self.phase = x, s
        last = int(np.argmax(s <= 0)) if np.any(s <= 0) else len(s) - 1
        # np.interp needs increasing abscissae: the samples up to (and including) the first s = 0, reversed
        self._s = s[: last + 1][::-1]
        self._x = x[: last + 1][::-1]

    @property
    def n_channels(self) -> int:
        return int(self.traces.shape[1])

    def __call__(self, s: float) -> np.ndarray:
        """S_nom(s) ``[C]``."""
        return np.array([np.interp(float(s), self._s, self._x[:, c]) for c in range(self.n_channels)])


class PerceptualCoupling:
    """The coupling term of eq. 2.21 for J joints and C channels: ``weights [J, C, K]``."""

    def __init__(self, weights: np.ndarray, nominal: NominalTraces, params: CouplingParams | None = None) -> None:
        self.params = params or CouplingParams()
        w = np.asarray(weights, dtype=np.float64)
        k = int(self.params.n_kernels)
        if w.ndim != 3 or w.shape[1:] != (nominal.n_channels, k):
            raise DMPError(f"coupling weights must be [joints, {nominal.n_channels} channels, {k} kernels], "
                           f"got {list(w.shape)}")
        if not np.isfinite(w).all():
            raise DMPError("coupling weights must be finite")
        self.weights, self.nominal = w, nominal
        self.centres, self.widths = self.params.centres, self.params.widths

    @classmethod
    def zeros(cls, n_joints: int, nominal: NominalTraces, params: CouplingParams | None = None) -> "PerceptualCoupling":
        params = params or CouplingParams()
        return cls(np.zeros((n_joints, nominal.n_channels, int(params.n_kernels))), nominal, params)

    @property
    def theta(self) -> np.ndarray:
        """Search parameters ``[J * C * K]`` (joint-major, then channel, then kernel)."""
        return self.weights.reshape(-1).copy()

    def with_theta(self, theta: np.ndarray) -> "PerceptualCoupling":
        theta = np.asarray(theta, dtype=np.float64)
        if theta.shape != (self.weights.size,):
            raise DMPError(f"coupling theta must be [{self.weights.size}] (joints x channels x kernels), "
                           f"got {list(theta.shape)}")
        return PerceptualCoupling(theta.reshape(self.weights.shape), self.nominal, self.params)

    def term(self, s: float, current: np.ndarray) -> np.ndarray:
        """The added forcing ``[J]`` at phase ``s`` with the current channels ``current [C]``."""
        cur = np.asarray(current, dtype=np.float64)
        if cur.shape != (self.nominal.n_channels,):
            raise DMPError(f"current sensing channels must be [{self.nominal.n_channels}], got {list(cur.shape)}")
        s = float(s)
        if s <= 0:
            return np.zeros(self.weights.shape[0])
        phi = gaussian_kernels(s, self.centres, self.widths)  # [K]
        diff = self.nominal(s) - cur  # [C]
        return np.einsum("jck,c,k->j", self.weights, diff, phi) * s
