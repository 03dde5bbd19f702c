"""A recording of the cable world before its realism model (commit d6e9173) still re-runs exactly (issue 7, part 0).

``tests/record/data/cable_before_realism.mcap``: ``recipes/collect.py collect.rollouts=1 env.world.episode_steps=25``
run on that commit. Its embedded config lacks the keys the realism model added; replay gives them the values that
switch them off (``tactrl.envs.PRE_REALISM_VALUES``), never today's defaults.
"""

from __future__ import annotations

from pathlib import Path

from hydra.utils import instantiate
from omegaconf import OmegaConf

from tactrl.data._replay import rerun_episode, rerun_recordings
from tactrl.envs import PRE_REALISM_VALUES, complete_recorded_cable_config
from tactrl.record import iter_episodes, read_meta

OLD = Path(__file__).resolve().parents[1] / "record" / "data" / "cable_before_realism.mcap"


def test_a_recording_of_the_world_before_realism_reruns_to_deviation_zero():
    out = rerun_recordings([OLD], None)
    assert out["episodes"] == 1 and out["steps"] == 25
    assert out["max_abs_deviation"] == 0.0, out["max_abs_deviation_by_key"]
    assert not any(out["mismatched_flags"].values()), out["mismatched_flags"]


def test_with_todays_defaults_for_the_missing_keys_the_old_recording_does_not_rerun():
    """The fill is what makes it exact: today's defaults in the keys the recording lacks move the field."""
    env = instantiate(OmegaConf.create(read_meta(OLD).config["env"]), _convert_="object")
    try:
        dev, _, _ = rerun_episode(env, next(iter(iter_episodes(OLD))).td)
    finally:
        env.close()
    assert dev["observation"] > 1e-3, dev


def test_completion_fills_only_missing_keys_and_names_them():
    recorded = {"_target_": "tactrl.envs.CableEnv", "world": {"rig_wedge_load_ratio": 0.7},
                "gelsight": {"relaxation_ratio": 0.5, "noise_std_mm": 0.02}}
    cfg, filled = complete_recorded_cable_config(recorded)
    assert cfg["world"]["rig_wedge_load_ratio"] == 0.7 and cfg["gelsight"]["relaxation_ratio"] == 0.5
    assert cfg["gelsight"]["noise_std_mm"] == 0.02 and cfg["gelsight"]["load_dependent_patch"] is False
    assert "world.rig_wedge_load_ratio" not in filled and "gelsight.load_dependent_patch" in filled
    assert len(filled) == sum(map(len, PRE_REALISM_VALUES.values())) - 2
    assert recorded["world"] == {"rig_wedge_load_ratio": 0.7}  # the recorded config is not changed
    today, none = complete_recorded_cable_config({"world": dict(PRE_REALISM_VALUES["world"]),
                                                  "gelsight": dict(PRE_REALISM_VALUES["gelsight"])})
    assert none == []
