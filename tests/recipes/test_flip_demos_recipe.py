"""recipes/flip_demos.py as a user runs it, with a tiny override: run folder, summary figures, plots, errors."""

from __future__ import annotations

import json

TINY = ("flip.rollouts=1", "flip.pages=[small]", "flip.progress=false", "flip.demos.hold_s=0.3")


def test_flip_demos_writes_summary_plots_and_metrics(recipe, tmp_path):
    out = tmp_path / "run"
    proc = recipe("flip_demos", "seed=2", *TINY, f"hydra.run.dir={out}")
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["seed"] == 2 and summary["rollouts"] == 1
    for family in ("semi_circular", "warping", "aggressive"):
        fam = summary["small"][family]
        for key in ("max_dpdc", "max_delectrode", "binder_displacement_mm", "final_page_angle_deg"):
            assert isinstance(fam[key], float), (family, key)
        assert fam["rollouts"] == 1
    assert summary["small"]["semi_circular"]["final_page_angle_deg"] > 150.0
    # every figure a family reports is explained, with units, in summary["legend"] (max_dpdc is a jump, not the
    # shift the plot shows)
    legend = summary["legend"]
    for key in summary["small"]["warping"]:
        if key != "rollouts":
            assert key in legend or "*_" + key.rsplit("_", 1)[-1] in legend, key
    assert "max_pdc_shift" in legend["max_dpdc"]
    assert (out / "plots" / "apical_tuft_small.png").stat().st_size > 20_000
    assert (out / "plots" / "binder_displacement.png").stat().st_size > 10_000
    assert list((out / "metrics").rglob("*.csv")), "metrics/ holds the TorchRL CSV logger's scalars"
    assert (out / ".hydra" / "config.yaml").exists()


def test_when_a_family_is_misspelt_expect_an_error_naming_it(recipe, tmp_path):
    proc = recipe("flip_demos", *TINY, "flip.families=[semi_circle]", f"hydra.run.dir={tmp_path / 'bad'}")
    assert proc.returncode != 0
    assert "semi_circle" in proc.stderr


def test_when_a_key_is_misspelt_expect_hydra_to_name_it(recipe, tmp_path):
    proc = recipe("flip_demos", *TINY, "flip.rollout=3", f"hydra.run.dir={tmp_path / 'bad'}")
    assert proc.returncode != 0
    assert "rollout" in proc.stderr


def test_flip_demos_records_each_rollout_with_pac_at_its_own_rate(recipe, tmp_path):
    import torch

    from tactrl.record import iter_episodes

    out = tmp_path / "run"
    proc = recipe("flip_demos", *TINY, "flip.families=[semi_circular,warping]", f"hydra.run.dir={out}")
    assert proc.returncode == 0, proc.stderr[-3000:]
    path = out / "recordings" / "flip_demos_small.mcap"
    episodes = list(iter_episodes(path))
    assert len(episodes) == 2 and all(e.complete for e in episodes)
    td = episodes[0].td
    assert td["tactile", "pac"].shape[1:] == (2, 22)  # sub-step samples reassembled per 10 ms step
    assert torch.isfinite(td["tactile", "pdc"]).all()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["recordings"]["small"] == str(path)


def test_a_large_page_recording_replays_in_the_same_world(recipe, tmp_path):
    """The recording names the env as built (page, seed), so a re-run rebuilds the large page and the same
    BioTac units: deviations are exactly zero."""
    out = tmp_path / "run"
    proc = recipe("flip_demos", *TINY[1:], "flip.rollouts=1", "flip.pages=[large]", "flip.families=[warping]",
                  f"hydra.run.dir={out}")
    assert proc.returncode == 0, proc.stderr[-3000:]
    rep = tmp_path / "replay"
    proc = recipe("replay", f"recordings={out / 'recordings'}", "rerun_episodes=1", f"hydra.run.dir={rep}")
    assert proc.returncode == 0, proc.stderr[-3000:]
    rerun = json.loads((rep / "summary.json").read_text())["rerun"]
    assert rerun["episodes"] == 1 and rerun["max_abs_deviation"] == 0.0
    assert not any(rerun["mismatched_flags"].values())
