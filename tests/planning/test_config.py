"""conf/planner/mpc.yaml through Hydra's ConfigStore: defaults from the dissertation, typos and wrong types
fail at start naming the key."""

from __future__ import annotations

from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from hydra.errors import ConfigCompositionException
from omegaconf import OmegaConf
from omegaconf.errors import ConfigKeyError, ValidationError

from tactrl.config import register_configs
from tactrl.envs import CableWorldParams
from tactrl.planning import MPCParams

CONF = Path(__file__).resolve().parents[2] / "conf"


@pytest.fixture
def primary(tmp_path):
    register_configs()
    (tmp_path / "plan_only.yaml").write_text(
        f"defaults:\n  - planner: mpc\n  - _self_\nhydra:\n  searchpath:\n    - file://{CONF}\n")
    return tmp_path


def _compose(primary, overrides=()):
    with initialize_config_dir(config_dir=str(primary), version_base=None):
        return compose(config_name="plan_only", overrides=list(overrides))


def test_mpc_yaml_gives_the_dissertation_defaults(primary):
    cfg = _compose(primary)
    p = MPCParams.from_mapping(OmegaConf.to_container(cfg.planner))
    assert p.horizon == 25  # §3.4.6
    assert p.max_speed_m_per_s == CableWorldParams().max_speed_m_per_s  # the cable env's speed bound
    assert p == MPCParams()  # the YAML and the dataclass agree


def test_overrides_are_typed(primary):
    cfg = _compose(primary, ["planner.mode=exact", "planner.feedback_gain=[[-0.01,0],[0,-0.01]]",
                             "planner.state_weight=[1,2]"])
    p = MPCParams.from_mapping(OmegaConf.to_container(cfg.planner))
    assert p.mode == "exact" and p.feedback_gain == [[-0.01, 0.0], [0.0, -0.01]] and p.state_weight == [1.0, 2.0]


@pytest.mark.parametrize("override", ["planner.horizn=3", "planner.horizon=abc"])
def test_when_override_is_misspelt_or_mistyped_expect_error_naming_the_key(primary, override):
    with pytest.raises((ConfigCompositionException, ConfigKeyError, ValidationError)) as err:
        _compose(primary, [override])
    assert override.split("=")[0].split(".")[-1] in str(err.value) + str(err.value.__cause__)


def test_planner_errors_keep_their_context_through_pickling():
    import pickle

    from tactrl.planning import PlannerConfigError, PlannerError, UnsupportedModelError

    for err in (PlannerError("x", status="bad_file", path="/a"), UnsupportedModelError("y", found="MaternKernel"),
                PlannerConfigError("z", key="planner.horizon")):
        back = pickle.loads(pickle.dumps(err))
        assert type(back) is type(err) and str(back) == str(err) and back.status == err.status
        assert back.context == err.context
