"""Every recipe: a bad value or input is one line naming it (exit 2, no traceback), and a folder holding files
tactrl did not write is refused before anything is written (a reviewer's reproducers)."""

from __future__ import annotations

import hashlib

import pytest

from tactrl.runs import guard_run_folder


def _one_line_error(proc, *needles: str) -> None:
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr, proc.stderr[-2000:]
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("error: ") and all(n in last for n in needles), last


@pytest.mark.parametrize("name,overrides,needles", [
    ("flip_nominal", ["page=medium"], ["page", "medium"]),
    ("flip_demos", ["flip.rollouts=0"], ["flip.rollouts"]),
    ("flip_demos", ["env.world.episode_steps=0"], ["env.world.episode_steps"]),
    ("flip_demos", ["+flip.demos.bogus=1"], ["flip.demos", "bogus"]),
    ("flip_adapt", ["nominal=/nonexistent/run"], ["/nonexistent/run"]),
    ("replay", ["recordings=/nonexistent/recordings"], ["/nonexistent/recordings"]),
    ("run_mpc", ["checkpoint=/nonexistent/run"], ["checkpoint"]),
    ("train_world_model", ["threads=0", "data.buffer=/nonexistent/buffer"], ["threads"]),
    ("run_mpc", ["logger.kind=x", "checkpoint=/nonexistent/run"], ["logger.kind"]),
])
def test_when_a_recipe_gets_a_bad_value_or_input_expect_one_line_naming_it(recipe, tmp_path, name, overrides, needles):
    _one_line_error(recipe(name, *overrides, f"hydra.run.dir={tmp_path / 'run'}", timeout=240), *needles)


def test_when_flip_demos_runs_into_a_folder_of_foreign_files_expect_refusal_and_the_files_kept(recipe, tmp_path):
    run = tmp_path / "run"
    (run / "plots").mkdir(parents=True)
    (run / "summary.json").write_text('{"mine": 1}')
    (run / "plots" / "binder_displacement.png").write_bytes(b"my figure")
    before = {p: hashlib.sha1(p.read_bytes()).hexdigest() for p in run.rglob("*") if p.is_file()}
    proc = recipe("flip_demos", "flip.rollouts=1", "flip.pages=[small]", "flip.families=[warping]",
                  f"hydra.run.dir={run}")
    _one_line_error(proc, str(run), "not a flip_demos run folder")
    assert {p: hashlib.sha1(p.read_bytes()).hexdigest() for p in before} == before


def test_guard_run_folder_tells_a_run_to_continue_from_a_foreign_folder(tmp_path):
    own, ckpt = {"checkpoints", "metrics", "plots", "summary.json"}, ["search.pt"]
    guard_run_folder(tmp_path, "x", own, ckpt)  # empty
    (tmp_path / ".hydra").mkdir()
    (tmp_path / "x.log").write_text("")
    (tmp_path / "metrics" / "scalars").mkdir(parents=True)  # empty folders hold nothing to overwrite
    guard_run_folder(tmp_path, "x", own, ckpt)
    (tmp_path / ".summary.json.k2j4.tmp").write_text("{")  # a killed atomic write's
    (tmp_path / "plots").mkdir()
    (tmp_path / "plots" / "a.png").write_bytes(b"")
    with pytest.raises(FileExistsError, match="holds an unfinished x run: pass resume=true"):
        guard_run_folder(tmp_path, "x", own, ckpt)
    guard_run_folder(tmp_path, "x", own, ckpt, resume=True)  # killed before its first checkpoint: continue
    with pytest.raises(FileExistsError, match="does not resume"):  # a recipe without checkpoints
        guard_run_folder(tmp_path, "x", own, resume=True)
    (tmp_path / "summary.json").write_text("{}")
    with pytest.raises(FileExistsError):  # a finished run (or someone's summary) without a checkpoint
        guard_run_folder(tmp_path, "x", own, ckpt, resume=True)
    (tmp_path / "checkpoints").mkdir()
    (tmp_path / "checkpoints" / "search.pt").write_bytes(b"")
    guard_run_folder(tmp_path, "x", own, ckpt)  # a run of this kind: its own resume rules apply
    (tmp_path / "thesis.tex").write_text("precious")
    with pytest.raises(FileExistsError, match="thesis.tex"):
        guard_run_folder(tmp_path, "x", own, ckpt, resume=True)


def test_a_sweep_folder_holding_a_foreign_summary_or_figure_is_refused_before_any_job(tmp_path):
    import json

    from tactrl.data._world_models import CompareWorldModels, check_sweep_folder

    check_sweep_folder(tmp_path)  # empty: fine
    (tmp_path / "plots").mkdir()
    (tmp_path / "plots" / "fig3_11_open_loop_errors.png").write_bytes(b"my figure")
    with pytest.raises(FileExistsError, match="fig3_11_open_loop_errors.png"):  # ours come after our summary
        check_sweep_folder(tmp_path)
    (tmp_path / "summary.json").write_text(json.dumps({"validation": {}, "per_seed": {}, "runs": {}}))
    check_sweep_folder(tmp_path)  # a previous comparison's: it may be redone
    (tmp_path / "summary.json").write_text('{"mine": 1}')
    with pytest.raises(SystemExit) as stop:  # Hydra would turn an exception into a warning and exit 0
        CompareWorldModels().on_multirun_start(config=_Sweep(tmp_path))
    assert stop.value.code == 2 and (tmp_path / "summary.json").read_text() == '{"mine": 1}'


class _Sweep:
    def __init__(self, folder):
        self.hydra = type("H", (), {"sweep": type("S", (), {"dir": str(folder)})()})()
