"""Shared planning fixtures: a latent SVGP fitted once per session to the polar reference system."""

from __future__ import annotations

import numpy as np
import pytest

from tactrl.planning import export_svgp, gp_dynamics
from tactrl.planning.testing import PolarLatentSystem, fit_latent_gp


@pytest.fixture(scope="session")
def polar_system() -> PolarLatentSystem:
    return PolarLatentSystem()


@pytest.fixture(scope="session")
def polar_gp(polar_system):
    """A small latent SVGP (30 inducing points) fitted to 400 transitions of the polar system."""
    return fit_latent_gp(polar_system, transitions=400, num_inducing=30, iterations=120, seed=0)


@pytest.fixture(scope="session")
def polar_dynamics(polar_gp):
    e = export_svgp(polar_gp.model, polar_gp.likelihood)
    return gp_dynamics(e, 2, input_shift=polar_gp.input_shift, input_scale=polar_gp.input_scale,
                       predicts_increment=True)


@pytest.fixture
def rng():
    return np.random.default_rng(0)
