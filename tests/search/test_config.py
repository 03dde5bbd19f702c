"""conf/search/*.yaml against their schemas: dissertation defaults, typos and bad values fail at start."""

from pathlib import Path

import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from hydra.errors import ConfigCompositionException
from hydra.utils import instantiate

from tactrl.config import register_configs
from tactrl.search import CMAES, MORE, SearchError, check_search_config

CONF = Path(__file__).resolve().parents[2] / "conf"


def _compose(name, overrides=()):
    """The ``search`` group as a recipe's defaults list would select it (``search=<name>``)."""
    register_configs()
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return compose(overrides=[f"+search={name}", *(f"search.{o}" if not o.startswith("+") else f"+search.{o[1:]}"
                                                        for o in overrides)]).search


def test_more_yaml_holds_the_section_2_5_2_values_and_instantiates():
    cfg = _compose("more")
    assert (cfg.epsilon, cfg.beta, cfg.initial_pool, cfg.samples_per_update, cfg.pool_size) == (0.1, 0.075, 40, 5, 40)
    assert check_search_config(cfg, dim=30)["epsilon"] == 0.1
    search = instantiate(cfg, np.zeros(30), np.eye(30), seed=0)
    assert isinstance(search, MORE) and search.config["beta"] == 0.075


def test_cmaes_yaml_instantiates_with_the_same_call():
    cfg = _compose("cmaes")
    search = instantiate(cfg, np.zeros(30), np.eye(30), seed=0)
    assert isinstance(search, CMAES) and search.popsize == 14


def test_when_a_key_is_misspelt_expect_hydra_to_name_it():
    with pytest.raises(ConfigCompositionException, match="epsilom"):
        _compose("more", ["epsilom=0.2"])
    with pytest.raises(ConfigCompositionException, match="initial_pool"):
        _compose("more", ["initial_pool=forty"])


@pytest.mark.parametrize("override,key", [
    ("epsilon=-0.1", "search.epsilon"), ("beta=-1", "search.beta"), ("initial_pool=0", "search.initial_pool"),
    ("samples_per_update=0", "search.samples_per_update"), ("pool_size=20", "search.pool_size"),
    ("surrogate=cubic", "search.surrogate"), ("curvature=maybe", "search.curvature"),
])
def test_when_a_value_is_out_of_range_expect_the_check_at_start_to_name_the_key(override, key):
    cfg = _compose("more", [override])
    with pytest.raises(SearchError) as info:
        check_search_config(cfg, dim=30)
    assert info.value.key == key and str(info.value).startswith(key + ": expected")


def test_when_the_target_or_an_option_is_unknown_expect_error_naming_it():
    with pytest.raises(SearchError, match=r"search\._target_"):
        check_search_config({"_target_": "tactrl.search.PSO"})
    with pytest.raises(SearchError, match=r"search\.sigma: not an option of tactrl.search.CMAES"):
        check_search_config({"_target_": "tactrl.search.CMAES", "sigma": 1.0})
