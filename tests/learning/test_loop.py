"""The episodic search loop: §2.5.2's schedule, learning-curve batches, atomic checkpoints, exact resume."""

from __future__ import annotations

import numpy as np
import pytest

from tactrl.learning import EpisodicSearch, History, LearningError, Schedule, check_same_config


class ToySearch:
    """A stand-in with the ask/tell contract: samples around a mean that moves to the best sample of each tell."""

    def __init__(self, mean, cov, seed=0, scale=1.0):
        self.mean = np.asarray(mean, dtype=float)
        self.cov = np.asarray(cov, dtype=float)
        self.rng = np.random.default_rng(seed)
        self.config = {"algorithm": "toy", "scale": scale}
        self.told = []
        self.last_update = None

    def ask(self, n):
        return self.rng.multivariate_normal(self.mean, self.cov, size=n)

    def tell(self, samples, rewards):
        self.told.append(len(rewards))
        self.mean = samples[int(np.argmax(rewards))]
        self.last_update = {"kl": 0.01 * len(self.told), "skipped": None}

    def state_dict(self):
        return {"mean": self.mean.copy(), "rng": self.rng.bit_generator.state, "told": list(self.told)}

    def load_state_dict(self, d):
        self.mean = d["mean"].copy()
        self.rng.bit_generator.state = d["rng"]
        self.told = list(d["told"])


def quadratic(samples, first):
    r = -np.sum((samples - 1.0) ** 2, axis=1)
    return r, [{"distance": float(-x)} for x in r], 0.1 * len(r), 0.01 * len(r)


class Interrupt(Exception):
    pass


def make_loop(tmp_path, search, evaluate=quadratic, total=12, config=None):
    return EpisodicSearch(search, evaluate, Schedule(total, initial=4, per_update=2), tmp_path / "search.pt",
                          config or {"dims": 3, "search": search.config}, progress=False)


def test_the_loop_follows_the_schedule_and_improves_a_quadratic(tmp_path):
    search = ToySearch(np.zeros(3), np.eye(3))
    h = make_loop(tmp_path, search).run()
    assert search.told == [4, 2, 2, 2, 2]  # a pool, then an update every `per_update` rollouts
    assert h.rollouts == 12 and len(h.means) == 5
    assert np.mean(h.rewards[-2:]) > np.mean(h.rewards[:4])
    assert h.updates[-1] == {"kl": 0.05}  # numbers kept, None dropped
    assert h.sim_s == pytest.approx(1.2)


def test_learning_curve_batches_are_means_and_stds_of_consecutive_rollouts():
    h = History(rewards=list(np.arange(25.0)), records=[{"x": float(i)} for i in range(25)])
    curve = h.learning_curve(10)
    assert [c["rollouts"] for c in curve] == [10, 20]
    assert curve[0]["mean"] == pytest.approx(4.5) and curve[1]["std"] == pytest.approx(np.std(np.arange(10, 20)))
    assert h.batched("x", 10)[1]["mean"] == pytest.approx(14.5)


def test_a_resumed_run_ends_exactly_where_an_uninterrupted_one_ends(tmp_path):
    full = make_loop(tmp_path / "a", ToySearch(np.zeros(3), np.eye(3))).run()
    calls = {"n": 0}

    def dies_on_the_third_tell(samples, first):
        calls["n"] += 1
        if calls["n"] == 3:
            raise Interrupt
        return quadratic(samples, first)

    with pytest.raises(Interrupt):
        make_loop(tmp_path / "b", ToySearch(np.zeros(3), np.eye(3)), dies_on_the_third_tell).run()
    loop = make_loop(tmp_path / "b", ToySearch(np.zeros(3), np.eye(3)))
    assert loop.restore(resume=True)
    assert loop.history.rollouts == 6  # two tells were checkpointed
    resumed = loop.run()
    np.testing.assert_array_equal(np.array(resumed.samples), np.array(full.samples))
    assert resumed.rewards == full.rewards


def test_when_resuming_with_another_search_config_expect_an_error_naming_the_key(tmp_path):
    make_loop(tmp_path, ToySearch(np.zeros(3), np.eye(3), scale=1.0)).run()
    other = ToySearch(np.zeros(3), np.eye(3), scale=2.0)
    with pytest.raises(LearningError, match=r"config\.search\.scale = 1\.0.*2\.0"):
        make_loop(tmp_path, other).restore(resume=True)


def test_when_a_checkpoint_exists_without_resume_expect_an_error_and_the_file_kept(tmp_path):
    make_loop(tmp_path, ToySearch(np.zeros(3), np.eye(3))).run()
    before = (tmp_path / "search.pt").read_bytes()
    with pytest.raises(FileExistsError, match="resume=true"):
        make_loop(tmp_path, ToySearch(np.zeros(3), np.eye(3))).restore(resume=False)
    assert (tmp_path / "search.pt").read_bytes() == before


def test_config_comparison_names_nested_keys():
    check_same_config({"a": 1, "b": {"c": [1.0, 2.0]}}, {"a": 1, "b": {"c": [1.0, 2.0]}})
    with pytest.raises(LearningError, match=r"config\.b\.c"):
        check_same_config({"a": 1, "b": {"c": [1.0, 2.0]}}, {"a": 1, "b": {"c": [1.0, 3.0]}})
    with pytest.raises(LearningError, match=r"config\.d = 2, this run has '<missing>'"):
        check_same_config({"a": 1, "d": 2}, {"a": 1})


def test_when_the_schedule_is_impossible_expect_an_error():
    with pytest.raises(LearningError, match="schedule"):
        Schedule(total=0, initial=4, per_update=2)
