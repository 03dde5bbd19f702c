"""``run_job``: a recipe's job under Hydra; a bad config value or input is told in one line (exit 2).

Only the recipes (``recipes/*.py``) import this module: it sits above every room, naming their error types.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from hydra.core.hydra_config import HydraConfig


def user_errors() -> tuple[type[BaseException], ...]:
    """What a user's config, input or robot can cause (each names its key, file, field or device), as opposed to
    a bug."""
    from .config import ConfigError
    from .hardware import HardwareError
    from .learning import LearningError
    from .models import ModelError
    from .planning import PlannerConfigError
    from .primitives import PrimitiveError
    from .record import RecordingError
    from .rewards import RewardError
    from .search import SearchError

    return (ConfigError, PlannerConfigError, ModelError, LearningError, PrimitiveError, RecordingError, RewardError,
            SearchError, HardwareError, FileExistsError, FileNotFoundError, NotADirectoryError, IsADirectoryError)


def run_job(job: Callable[[Any, str | Path], dict], cfg: Any) -> dict:
    """``job(cfg, <Hydra's output dir>)``; one of :func:`user_errors` becomes ``error: <message>`` on stderr and
    exit status 2, without a traceback."""
    try:
        return job(cfg, HydraConfig.get().runtime.output_dir)
    except user_errors() as err:
        print(f"error: {err}", file=sys.stderr)
        sys.exit(2)
