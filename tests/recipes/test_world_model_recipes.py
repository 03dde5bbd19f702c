"""recipes/train_world_model.py, train_latent_gp.py, compare_world_models.py on tiny cable-world data."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir

from tactrl.config import register_configs
from tactrl.data import collect_run, train_latent_gp_run, train_world_model_run
from tactrl.models import CheckpointMismatchError, LatentSVGP, ModelError, load_latent_gp, load_world_model

from .conftest import ROOT

CONF = str(ROOT / "conf")
# tiny sizes common to both models (a sweep over model=rssm,static takes only shared keys)
TINY = ["data.window=20", "world_model.epochs=2", "world_model.batch_size=4", "world_model.batches_per_epoch=2",
        "world_model.encoder_cells=[32,16]", "world_model.decoder_cells=[16,32]", "latent_gp.epochs=2",
        "latent_gp.num_inducing=16", "latent_gp.batches_per_epoch=2", "eval.windows=[10,20]", "eval.sequences=40",
        "data.val_sequences=10", "progress=false"]


def _cfg(name: str, overrides: list[str]):
    register_configs()
    with initialize_config_dir(config_dir=CONF, version_base="1.3"):
        return compose(config_name=name, overrides=overrides)


@pytest.fixture(scope="module")
def cable_run(tmp_path_factory) -> Path:
    """A collect run of 3 cable-world episodes of 60 steps (buffer + MCAP recording)."""
    out = tmp_path_factory.mktemp("collect")
    collect_run(_cfg("collect", ["collect.rollouts=3", "env.world.episode_steps=60", "collect.progress=false",
                                 "collect.plot_fields=0"]), out)
    return out


def test_train_world_model_then_latent_gp_write_complete_run_folders(tmp_path, cable_run):
    # in-process (the job recipes/train_world_model.py calls); the CLI itself is exercised by the compare test
    run = tmp_path / "rssm"
    train_world_model_run(_cfg("train_world_model", ["model=rssm", f"data.buffer={cable_run / 'buffer'}", *TINY,
                                                     "plots.fields=3", "plots.gp_samples=3", "plots.trajectories=6"]),
                          run)
    for f in ("checkpoints/world_model.pt", "checkpoints/latent_gp.pt", "checkpoints/world_model_train.pt",
              "checkpoints/latent_gp_train.pt", "validation_errors.pt"):
        assert (run / f).is_file(), f
    assert list((run / "metrics").rglob("*.csv")), "metrics/ holds the TorchRL CSV logger's scalars"
    for plot in ("learning_curves.png", "learning_curves_rssm.png", "latent_space.png", "field_reconstruction.png",
                 "open_loop_errors.png"):
        assert (run / "plots" / plot).stat().st_size > 5_000, plot
    summary = json.loads((run / "summary.json").read_text())
    assert summary["model"] == "rssm" and set(summary["validation"]) == {"10", "20"}
    for w in ("10", "20"):
        assert {"median", "mean", "hold_median"} <= set(summary["validation"][w])
        assert summary["validation"][w]["median"] > 0
    model = load_world_model(run)
    gp = load_latent_gp(run, world_model=model)
    assert isinstance(gp, LatentSVGP) and gp.dtype == torch.float64
    # train_latent_gp on that run (in-process: the same job the recipe calls)
    gp_run = tmp_path / "gp"
    s2 = train_latent_gp_run(_cfg("train_latent_gp", [f"checkpoint={run}", "latent_gp.epochs=2",
                                                      "latent_gp.num_inducing=8", "eval.windows=[10,20]",
                                                      "eval.sequences=40", "progress=false", "seed=1"]), gp_run)
    assert set(s2["validation"]) == {"10", "20"} and s2["world_model_run"] == str(run.resolve())
    gp2 = load_latent_gp(gp_run, world_model=model)
    assert gp2.num_inducing == 8 and gp2.provenance["world_model"]["run"] == str(run)


def test_compare_recipe_runs_end_to_end(recipe, tmp_path, cable_run):
    sweep = tmp_path / "sweep"
    proc = recipe("compare_world_models", "-m", f"data.buffer={cable_run / 'buffer'}", *TINY, "seed=0",
                  "plots.enabled=false", "hydra/launcher=basic", f"hydra.sweep.dir={sweep}")
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads((sweep / "summary.json").read_text())
    assert set(summary["validation"]) == {"rssm", "static"}
    for model in ("rssm", "static"):
        assert set(summary["validation"][model]) == {"10", "20"}
        assert summary["per_seed"][model].keys() == {"0"}
    assert (sweep / "plots" / "fig3_11_open_loop_errors.png").stat().st_size > 10_000
    for job in ("0", "1"):  # each job is a complete run folder
        assert (sweep / job / ".hydra" / "config.yaml").is_file() and (sweep / job / "summary.json").is_file()
    assert (sweep / "plots" / "learning_curves_static.png").is_file()


def test_static_model_trains_from_recordings_and_resumes(tmp_path, cable_run):
    run = tmp_path / "static"
    over = ["model=static", f"data.recordings={cable_run / 'recordings'}", *TINY, "world_model.num_inducing=16",
            "plots.enabled=false"]
    s1 = train_world_model_run(_cfg("train_world_model", over), run)
    assert s1["model"] == "static" and s1["data"]["episodes"] == 3
    with pytest.raises(FileExistsError, match="resume=true"):
        train_world_model_run(_cfg("train_world_model", over), run)
    s2 = train_world_model_run(_cfg("train_world_model", over + ["resume=true", "world_model.epochs=3"]), run)
    assert s2["world_model"]["resumed_from_epoch"] == 2 and s2["world_model"]["epochs"] == 3
    # a resume from this run's checkpoint with the other model fails naming the mismatch
    with pytest.raises(CheckpointMismatchError, match="kind"):
        train_world_model_run(_cfg("train_world_model", ["model=rssm", f"data.recordings={cable_run / 'recordings'}",
                                                         *TINY, "resume=true", "plots.enabled=false"]), run)


@pytest.mark.parametrize("override,key", [
    ("world_model.lr=-1", "world_model.lr"), ("data.val_fraction=1.5", "data.val_fraction"),
    ("latent_gp.num_inducing=0", "latent_gp.num_inducing"), ("world_model.latent_norm=cubic", "world_model.latent_norm"),
    ("eval.windows=[1]", "eval.windows"), ("seed=-1", "seed"), ("data.split_seed=-3", "data.split_seed"),
])
def test_when_a_config_value_is_out_of_range_expect_error_naming_the_key(tmp_path, cable_run, override, key):
    cfg = _cfg("train_world_model", [f"data.buffer={cable_run / 'buffer'}", *TINY, override])
    with pytest.raises(ModelError, match=key.replace(".", r"\.")):
        train_world_model_run(cfg, tmp_path / "run")
    assert not (tmp_path / "run" / "summary.json").exists()


def test_when_no_data_is_given_expect_error_naming_the_key(tmp_path):
    with pytest.raises(ModelError, match=r"data\.buffer"):
        train_world_model_run(_cfg("train_world_model", TINY), tmp_path / "run")


def test_when_the_buffer_is_shorter_than_a_window_expect_error_naming_window_and_length(tmp_path, cable_run):
    cfg = _cfg("train_world_model", [f"data.buffer={cable_run / 'buffer'}", *TINY, "data.window=100"])
    with pytest.raises(ModelError, match=r"data\.window.*61 frames \(60 steps\).*window of 100 frames"):
        train_world_model_run(cfg, tmp_path / "run")


def test_when_the_observation_size_differs_from_the_model_expect_failure_at_start_naming_both_sizes(tmp_path,
                                                                                                    cable_run):
    cfg = _cfg("train_world_model", [f"data.buffer={cable_run / 'buffer'}", *TINY, "world_model.obs_dim=200"])
    with pytest.raises(ModelError, match=r"observations of size 260.*obs_dim=200"):
        train_world_model_run(cfg, tmp_path / "run")
    assert not (tmp_path / "run" / "checkpoints" / "world_model_train.pt").exists()  # nothing trained


def test_when_a_key_is_misspelt_expect_failure_at_start_naming_it():
    with pytest.raises(Exception, match="epocs"):
        _cfg("train_world_model", ["world_model.epocs=3"])
    with pytest.raises(Exception, match="num_inducing"):  # a static-only key on the RSSM
        _cfg("train_world_model", ["model=rssm", "world_model.num_inducing=3"])


def test_when_the_data_path_does_not_exist_expect_one_line_naming_the_key(recipe, tmp_path):
    proc = recipe("train_world_model", "data.buffer=/nonexistent/buffer", f"hydra.run.dir={tmp_path / 'run'}")
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("error: data.buffer") and "/nonexistent/buffer does not exist" in last


def test_when_the_compare_sweep_has_a_missing_data_path_expect_one_line_and_no_traceback(recipe, tmp_path):
    proc = recipe("compare_world_models", "-m", "data.buffer=/nonexistent/buffer", "hydra/launcher=basic",
                  f"hydra.sweep.dir={tmp_path / 'sweep'}")
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr
    assert proc.stderr.count("error: data.buffer: /nonexistent/buffer does not exist") == 1, proc.stderr[-2000:]


@pytest.mark.parametrize("content", ["own_summary", "collect_run"])
def test_when_the_run_folder_is_not_a_model_run_expect_refusal_and_nothing_overwritten(tmp_path, cable_run, content):
    folder = tmp_path / "f"
    folder.mkdir()
    if content == "own_summary":  # a user's folder with a summary.json of their own
        (folder / "summary.json").write_text("mine")
    else:  # a collect run folder (its buffer beside it)
        (folder / "buffer").mkdir()
        (folder / "summary.json").write_text("collect")
    for resume in (False, True):
        with pytest.raises(FileExistsError, match="not a world-model run folder"):
            train_world_model_run(_cfg("train_world_model", [f"data.buffer={cable_run / 'buffer'}", *TINY,
                                                             f"resume={str(resume).lower()}"]), folder)
    assert (folder / "summary.json").read_text() in ("mine", "collect")
    expected = ["summary.json"] if content == "own_summary" else ["buffer", "summary.json"]
    assert sorted(p.name for p in folder.iterdir()) == expected
