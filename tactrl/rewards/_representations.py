"""Low-dimensional representations of the BioTac traces (dissertation §2.4.6) for perceptual coupling.

Legend: x -> the 10 tuft features ``[..., 10]`` of one 100 Hz sample, in the order of ``TUFT_CHANNELS``:
(P_dc, E7, E8, E9, E10) of the top finger, then of the bottom finger (BioTac counts), each taken relative to
the rollout's first sample (the page gripped at home: the usual BioTac tare, which also removes each unit's
electrode offsets); mu, sd -> the per-channel normalisation fitted on the nominal learning traces (§2.4.6: "we
normalize the data on each signal individually using sensing traces collected from the nominal trajectory
learning experiments"); S -> the representation's channels.

- apical tuft (4-D): S = ((P_dc, mean(E7..E10)) per finger - mu) / sd, each of the 4 signals normalised
  individually (``ApicalTuftRepresentation``).
- PCA (3-D): z = (x - mu) / sd (10-D), S = V^T z with V ``[10, 3]`` the leading eigenvectors of the covariance
  of z over the nominal traces — "three PCA eigenvalues" in the text's words (``PCARepresentation``); the
  fraction of the total variance they explain is ``explained_variance_ratio`` (the dissertation found 96 %:
  45.8 / 38.7 / 11.5 %). The projection is fitted once, at the start of an adaptation experiment.

Both are affine maps S = W (x - mu) of the tuft features, so they are fitted from the first and second moments
of the nominal traces (:class:`FeatureMoments`, accumulated rollout by rollout) and applied to one sample (the
closed-loop coupling) or to whole traces ``[..., T, 10]`` alike. Eigenvector signs are fixed so each
component's largest-magnitude loading is positive.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from ._errors import RepresentationError

TUFT_ELECTRODES = (7, 8, 9, 10)  # 1-based, on the apical tuft (fig. 2.4b)
FINGERS = ("top", "bottom")
TUFT_CHANNELS = tuple(f"{c}_{f}" for f in FINGERS for c in ("pdc", "e7", "e8", "e9", "e10"))
N_FEATURES = len(TUFT_CHANNELS)
REPRESENTATIONS = ("apical", "pca")


def _np(x) -> np.ndarray:
    return np.asarray(x.detach().cpu() if isinstance(x, torch.Tensor) else x, dtype=np.float64)


def tuft_features(pdc, electrodes, name: str = "tuft features") -> np.ndarray:
    """``pdc [..., 2]`` and ``electrodes [..., 2, 19]`` (counts) -> x ``[..., 10]`` in ``TUFT_CHANNELS`` order."""
    p, e = _np(pdc), _np(electrodes)
    if p.shape[-1:] != (2,) or e.shape[-2:] != (2, 19) or p.shape[:-1] != e.shape[:-2]:
        raise RepresentationError(f"{name}: need pdc [..., 2] and electrodes [..., 2, 19] (fingers top, bottom; 19 "
                                  f"electrodes), got {list(p.shape)} and {list(e.shape)}", name)
    tuft = e[..., [j - 1 for j in TUFT_ELECTRODES]]  # [..., 2, 4]
    return np.concatenate([p[..., :, None], tuft], axis=-1).reshape(*p.shape[:-1], N_FEATURES)


def tared_features(pdc, electrodes, name: str = "tuft features") -> np.ndarray:
    """Tuft features of whole traces ``[..., T, 2]`` / ``[..., T, 2, 19]`` relative to each trace's first sample
    ``[..., T, 10]``."""
    x = tuft_features(pdc, electrodes, name)
    if x.ndim < 2:
        raise RepresentationError(f"{name}: traces need a time axis, got features of shape {list(x.shape)}", name)
    return x - x[..., :1, :]


@dataclass
class FeatureMoments:
    """Running count, sum and sum of outer products of tuft features (float64), for the normalisation and PCA."""

    count: int = 0
    total: np.ndarray = field(default_factory=lambda: np.zeros(N_FEATURES))
    outer: np.ndarray = field(default_factory=lambda: np.zeros((N_FEATURES, N_FEATURES)))

    def add(self, features) -> "FeatureMoments":
        x = _np(features)
        if x.shape[-1] != N_FEATURES:
            raise RepresentationError(f"FeatureMoments: features must have {N_FEATURES} channels ({', '.join(TUFT_CHANNELS)}), "
                                      f"got {x.shape[-1]}", "moments")
        x = x.reshape(-1, N_FEATURES)
        if not np.isfinite(x).all():
            raise RepresentationError("FeatureMoments: features must be finite", "moments")
        self.count += x.shape[0]
        self.total = self.total + x.sum(axis=0)
        self.outer = self.outer + x.T @ x
        return self

    @property
    def mean(self) -> np.ndarray:
        return self.total / max(self.count, 1)

    def covariance(self, transform: np.ndarray | None = None) -> np.ndarray:
        """Population covariance of ``transform @ x`` (``transform [C, 10]``, default identity) ``[C, C]``."""
        if self.count < 2:
            raise RepresentationError(f"FeatureMoments: need >= 2 samples to fit a representation, have {self.count}",
                                      "moments")
        m = self.mean
        cov = self.outer / self.count - np.outer(m, m)
        a = np.eye(N_FEATURES) if transform is None else transform
        return a @ cov @ a.T

    def state_dict(self) -> dict:
        return {"count": self.count, "total": self.total.tolist(), "outer": self.outer.tolist()}

    @classmethod
    def from_state_dict(cls, d: dict) -> "FeatureMoments":
        return cls(int(d["count"]), np.asarray(d["total"], dtype=np.float64), np.asarray(d["outer"], dtype=np.float64))

    @classmethod
    def of(cls, features) -> "FeatureMoments":
        return cls().add(features)


class _AffineRepresentation:
    """S = W (x - mu): subclasses set ``name``, ``channels``, ``W [C, 10]``, ``mu [10]``."""

    name: str = ""
    channels: tuple[str, ...] = ()

    def __init__(self, weight: np.ndarray, offset: np.ndarray) -> None:
        self.weight = np.asarray(weight, dtype=np.float64)
        self.offset = np.asarray(offset, dtype=np.float64)
        if self.weight.shape != (len(self.channels), N_FEATURES) or self.offset.shape != (N_FEATURES,):
            raise RepresentationError(f"{self.name} representation: weight must be [{len(self.channels)}, {N_FEATURES}] "
                                      f"and offset [{N_FEATURES}], got {list(self.weight.shape)}, "
                                      f"{list(self.offset.shape)}", self.name)
        if not (np.isfinite(self.weight).all() and np.isfinite(self.offset).all()):
            raise RepresentationError(f"{self.name} representation: non-finite parameters", self.name)

    @property
    def n_channels(self) -> int:
        return len(self.channels)

    def __call__(self, features) -> np.ndarray:
        """Tuft features ``[..., 10]`` (tared counts) -> S ``[..., C]``."""
        x = _np(features)
        if x.ndim < 1 or x.shape[-1] != N_FEATURES:
            raise RepresentationError(
                f"{self.name} representation: features must have {N_FEATURES} channels ({', '.join(TUFT_CHANNELS)}), "
                f"got shape {list(x.shape)}", self.name)
        return (x - self.offset) @ self.weight.T

    def traces(self, pdc, electrodes) -> np.ndarray:
        """Whole rollouts: ``pdc [..., T, 2]``, ``electrodes [..., T, 2, 19]`` (counts) -> S ``[..., T, C]``, each
        trace tared to its first sample."""
        return self(tared_features(pdc, electrodes, f"{self.name} representation"))

    def state_dict(self) -> dict:
        return {"name": self.name, "weight": self.weight.tolist(), "offset": self.offset.tolist(), **self._extra()}

    def _extra(self) -> dict:
        return {}


def _std(var: np.ndarray, name: str) -> np.ndarray:
    sd = np.sqrt(np.maximum(var, 0.0))
    if not (sd > 1e-9).all():
        bad = int(np.argmin(sd))
        raise RepresentationError(f"{name} representation: channel {bad} has no variance in the nominal traces; "
                                  "cannot normalise it", name)
    return sd


class ApicalTuftRepresentation(_AffineRepresentation):
    """§2.4.6 (i): P_dc and the mean of E7–E10 per finger, each normalised on the nominal traces (4-D)."""

    name = "apical"
    channels = ("pdc_top", "tuft_top", "pdc_bottom", "tuft_bottom")

    @staticmethod
    def selection() -> np.ndarray:
        """The 4 x 10 map from tuft features to (P_dc, mean E7–E10) per finger."""
        a = np.zeros((4, N_FEATURES))
        for f in range(2):
            a[2 * f, 5 * f] = 1.0
            a[2 * f + 1, 5 * f + 1: 5 * f + 5] = 0.25
        return a

    @classmethod
    def fit(cls, moments: FeatureMoments) -> "ApicalTuftRepresentation":
        a = cls.selection()
        sd = _std(np.diag(moments.covariance(a)), cls.name)
        return cls(a / sd[:, None], moments.mean)


class PCARepresentation(_AffineRepresentation):
    """§2.4.6 (ii): the 10 tuft features normalised per channel and projected on their 3 leading principal
    components, fitted on the nominal traces."""

    name = "pca"
    channels = ("pc1", "pc2", "pc3")

    def __init__(self, weight: np.ndarray, offset: np.ndarray, explained_variance_ratio: np.ndarray,
                 components: np.ndarray | None = None, scale: np.ndarray | None = None) -> None:
        super().__init__(weight, offset)
        self.explained_variance_ratio = np.asarray(explained_variance_ratio, dtype=np.float64)
        self.components = None if components is None else np.asarray(components, dtype=np.float64)  # [3, 10]
        self.scale = None if scale is None else np.asarray(scale, dtype=np.float64)  # sd [10]

    @classmethod
    def fit(cls, moments: FeatureMoments, n_components: int = 3) -> "PCARepresentation":
        """Eigen-decomposition of the normalised features' covariance (correlation matrix) ``[10, 10]``."""
        if n_components != 3:
            raise RepresentationError(f"pca representation: §2.4.6 uses 3 components, got {n_components}", cls.name)
        cov = moments.covariance()
        sd = _std(np.diag(cov), cls.name)
        corr = cov / np.outer(sd, sd)
        evals, evecs = torch.linalg.eigh(torch.as_tensor(corr, dtype=torch.float64))
        evals, evecs = evals.numpy()[::-1], evecs.numpy()[:, ::-1]
        comps = evecs[:, :n_components].T.copy()  # [3, 10]
        signs = np.sign(comps[np.arange(n_components), np.argmax(np.abs(comps), axis=1)])
        comps *= signs[:, None]
        ratio = np.maximum(evals, 0.0) / np.maximum(evals, 0.0).sum()
        return cls(comps / sd[None, :], moments.mean, ratio[:n_components], comps, sd)

    @property
    def explained_variance(self) -> float:
        """Fraction of the normalised 10-D variance the 3 components explain (the dissertation's 96 %)."""
        return float(self.explained_variance_ratio.sum())

    def _extra(self) -> dict:
        return {"explained_variance_ratio": self.explained_variance_ratio.tolist(),
                "components": None if self.components is None else self.components.tolist(),
                "scale": None if self.scale is None else self.scale.tolist()}


def fit_representation(name: str, moments: FeatureMoments) -> ApicalTuftRepresentation | PCARepresentation:
    """``"apical"`` or ``"pca"`` fitted on the nominal traces' moments."""
    if name == "apical":
        return ApicalTuftRepresentation.fit(moments)
    if name == "pca":
        return PCARepresentation.fit(moments)
    raise RepresentationError(f"representation must be one of {list(REPRESENTATIONS)}, got {name!r}", "representation")


def representation_from_state_dict(d: dict) -> ApicalTuftRepresentation | PCARepresentation:
    name = d.get("name")
    if name == "apical":
        return ApicalTuftRepresentation(np.asarray(d["weight"]), np.asarray(d["offset"]))
    if name == "pca":
        return PCARepresentation(np.asarray(d["weight"]), np.asarray(d["offset"]),
                                 np.asarray(d["explained_variance_ratio"]),
                                 None if d.get("components") is None else np.asarray(d["components"]),
                                 None if d.get("scale") is None else np.asarray(d["scale"]))
    raise RepresentationError(f"representation must be one of {list(REPRESENTATIONS)}, got {name!r}", "representation")
