"""Episodic policy search on the page world (dissertation §2.4.4–2.4.5, §2.5.2–2.5.4): the jobs behind
``recipes/flip_nominal.py`` and ``recipes/flip_adapt.py``, the ask/tell loop they share, and the learned skill on
disk.

This room sits on top (it uses envs, primitives, rewards, search, data, runs, viz), just under the recipes: an
episodic search loop is its own job family — samples, rollouts, rewards, an updatable distribution and its
checkpoint — not data collection, which is what ``tactrl.data`` holds.
"""

from ._episodes import Episode, episode_from_rollout, run_episode
from ._errors import LearningError
from ._loop import EpisodicSearch, History, Schedule, check_same_config
from ._adapt import AdaptationProblem, RepresentationSense, flip_adapt_run
from ._nominal import NominalEvaluator, flip_nominal_run
from ._skill import NominalSkill, load_skill

__all__ = [
    "AdaptationProblem",
    "Episode",
    "EpisodicSearch",
    "History",
    "LearningError",
    "NominalEvaluator",
    "NominalSkill",
    "RepresentationSense",
    "Schedule",
    "check_same_config",
    "episode_from_rollout",
    "flip_adapt_run",
    "flip_nominal_run",
    "load_skill",
    "run_episode",
]
