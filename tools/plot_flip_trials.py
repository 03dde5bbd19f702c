"""Figures across independent trials (the dissertation plots three per experiment): learning curves of several
flip_nominal or flip_adapt runs together (figs. 2.5, 2.10, 2.12), and for flip_adapt runs the trace distributions
and reward boxes of every trial against the nominal (figs. 2.11, 2.13, 2.14).

    python tools/plot_flip_trials.py multirun/flip_adapt/<date>/<time>/{0,1,2} --out plots/adapt_pca_known
    python tools/plot_flip_trials.py <flip_nominal run> <flip_nominal run, search=cmaes> --labels MORE CMA-ES --out ...

Each run folder must hold a finished run (summary.json). Prints one JSON line per figure written.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from omegaconf import OmegaConf

from tactrl.learning import load_skill
from tactrl.rewards import fit_representation, trace_reward


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--labels", nargs="*", default=None)
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from tactrl.viz import plot_reward_boxes, plot_trace_distributions

    summaries = []
    for run in args.runs:
        path = run / "summary.json"
        if not path.is_file():
            raise SystemExit(f"{run}: no summary.json (not a finished flip_nominal / flip_adapt run)")
        summaries.append(json.loads(path.read_text()))
    labels = args.labels or [f"trial {i + 1} ({s.get('search', '').rsplit('.', 1)[-1]}, seed {s.get('seed')})"
                             for i, s in enumerate(summaries)]
    if len(labels) != len(summaries):
        raise SystemExit(f"--labels: need {len(summaries)} labels, got {len(labels)}")
    args.out.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    for i, (s, label) in enumerate(zip(summaries, labels)):
        c = s["learning_curve"]
        x = np.array([r["rollouts"] for r in c])
        m, sd = np.array([r["mean"] for r in c]), np.array([r["std"] for r in c])
        ax.plot(x, m, color=f"C{i}", label=label)
        ax.fill_between(x, m - sd, m + sd, color=f"C{i}", alpha=0.15)
    ax.set_xlabel("rollouts")
    ax.set_ylabel("reward, mean ± sd per 10 rollouts")
    lows = np.concatenate([[r["mean"] - r["std"] for r in s["learning_curve"]] for s in summaries])
    highs = np.concatenate([[r["mean"] for r in s["learning_curve"]] for s in summaries])
    if lows.min() < 10 * min(-1e-9, highs.max()):
        ax.set_yscale("symlog", linthresh=max(1e-3, float(np.median(np.abs(highs)))))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(args.out / "learning_curves.png", dpi=110)
    plt.close(fig)
    print(json.dumps({"figure": "learning_curves", "path": str(args.out / "learning_curves.png")}))
    if "representation" not in summaries[0]:
        return
    # adaptation trials: traces and per-channel rewards against the nominal
    cfg = OmegaConf.load(args.runs[0] / ".hydra" / "config.yaml")
    skill = load_skill(cfg.nominal)
    rep = fit_representation(summaries[0]["representation"], skill.moments)
    nominal = rep.traces(skill.pdc, skill.electrodes)
    nom_mean = nominal.mean(0)
    with np.load(args.runs[0] / "traces" / "initial.npz") as z:
        before = rep.traces(z["pdc"], z["electrodes"])
    groups = {f"nominal on its {skill.page} page": nominal, "before adaptation": before}
    colours = {f"nominal on its {skill.page} page": "tab:blue", "before adaptation": "tab:red"}
    boxes = {"before": trace_reward(before, nom_mean, per_channel=True)}
    for i, (run, label) in enumerate(zip(args.runs, labels)):
        with np.load(run / "traces" / "final.npz") as z:
            after = rep.traces(z["pdc"], z["electrodes"])
        groups[label] = after
        colours[label] = f"C{i + 2}"
        boxes[label] = trace_reward(after, nom_mean, per_channel=True)
    if cfg.get("reference"):
        ref = load_skill(cfg.reference)
        ideal = rep.traces(ref.pdc, ref.electrodes)
        groups[f"{ref.page}-page nominal (ideal)"] = ideal
        colours[f"{ref.page}-page nominal (ideal)"] = "tab:green"
        boxes["ideal"] = trace_reward(ideal, nom_mean, per_channel=True)
    step_s = skill.step_s
    title = f"{rep.name} representation, goal {summaries[0]['goal']}"
    plot_trace_distributions(groups, rep.channels, step_s, args.out / "traces_vs_nominal.png", colours, title)
    plot_reward_boxes(boxes, args.out / "reward_boxes.png", title + ": eq. 2.22 per channel", channels=rep.channels,
                      colours={"before": "tab:red", "ideal": "tab:green"})
    for name in ("traces_vs_nominal", "reward_boxes"):
        print(json.dumps({"figure": name, "path": str(args.out / f"{name}.png")}))


if __name__ == "__main__":
    main()
