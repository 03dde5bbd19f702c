"""Helpers to run recipes as a user would: ``python recipes/NAME.py overrides...`` in a subprocess."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def run_recipe(name: str, *overrides: str, cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    # the checkout under test first: a venv's editable install may point at another worktree of the project
    path = os.pathsep.join([str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])
    env = {**os.environ, "HYDRA_FULL_ERROR": "0", "PYTHONUNBUFFERED": "1", "PYTHONPATH": path}
    return subprocess.run([sys.executable, str(ROOT / "recipes" / f"{name}.py"), *overrides], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout, env=env)


@pytest.fixture
def recipe(tmp_path):
    def _run(name: str, *overrides: str, timeout: float = 300) -> subprocess.CompletedProcess:
        return run_recipe(name, *overrides, cwd=tmp_path, timeout=timeout)

    return _run
