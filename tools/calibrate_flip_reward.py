"""Calibrate the nominal reward's weights (eq. 2.16, 2.18, 2.20) from measured demonstration statistics.

    python tools/calibrate_flip_reward.py [--rollouts 15] [--seed 0] [--pages small large]

Rolls out the §2.4.3 demonstration families in the page world (as ``recipes/flip_demos.py`` does), measures
per rollout (Gamma_1 + Gamma_2)^2 (eq. 2.17), (Lambda_1 + Lambda_2)^2 (eq. 2.19) and D (mm), and derives
alpha, sigma, lambda per page with :func:`tactrl.rewards.calibrate_nominal_weights` (the rule is in
``tactrl/rewards/_nominal.py``). Prints one JSON line per page and family (the statistics), one per page with
the weights, the reward terms each family then gets, and the same with §2.5.2's printed weights for
comparison; ``--write`` rewrites ``conf/reward/nominal.yaml`` with the numbers and the statistics in a comment
(run it with both pages).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from tactrl.data import rollout_demo
from tactrl.envs import PageFlipEnv
from tactrl.primitives import FAMILIES, make_demonstrations
from tactrl.rewards import DemoRewardStats, NominalRewardWeights, calibrate_nominal_weights, nominal_reward

PAPER = {"small": NominalRewardWeights(alpha=0.0075, sigma=0.05, lam=2.5),  # §2.5.2
         "large": NominalRewardWeights(alpha=0.0075, sigma=0.0125, lam=2.5)}
ROOT = Path(__file__).resolve().parents[1]


def traces(rollout):
    cat = lambda key: torch.cat([rollout[key][:1], rollout["next"][key]]).numpy()  # noqa: E731
    return cat(("tactile", "pdc")), cat(("tactile", "electrodes")), cat(("state", "binder_marker_yz"))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rollouts", type=int, default=15)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--pages", nargs="+", default=["small", "large"])
    ap.add_argument("--marker-share", type=float, default=0.25)
    ap.add_argument("--write", action="store_true", help="rewrite conf/reward/nominal.yaml (both pages)")
    args = ap.parse_args()
    results = {}
    for pi, page in enumerate(args.pages):
        env = PageFlipEnv(page=page, seed=args.seed + 1000 * pi)
        stats, raw = {}, {}
        t0 = time.perf_counter()
        for fi, family in enumerate(FAMILIES):
            demos = make_demonstrations(family, args.rollouts, env.geometry, env.arm,
                                        seed=args.seed * 7919 + 100 * pi + fi)
            raw[family] = [traces(rollout_demo(env, d)) for d in demos]  # rollouts differ in length
            per = [DemoRewardStats.from_traces(*r) for r in raw[family]]
            s = DemoRewardStats(*(np.array([getattr(x, k) for x in per]) for k in ("gamma_sq", "lam_sq", "binder_mm")))
            stats[family] = s
            print(json.dumps({"page": page, "family": family, "rollouts": args.rollouts,
                              "gamma_sum_sq_mean": float(s.gamma_sq.mean()), "lambda_sum_sq_mean": float(s.lam_sq.mean()),
                              "binder_mm_mean": float(s.binder_mm.mean()), "binder_mm_std": float(s.binder_mm.std())}),
                  flush=True)
        env.close()
        w = calibrate_nominal_weights(stats["warping"], stats["aggressive"], marker_share=args.marker_share)
        terms = {}
        for label, weights in (("calibrated", w), ("paper", PAPER[page])):
            terms[label] = {}
            for family in FAMILIES:
                rs = [nominal_reward(*r, weights) for r in raw[family]]
                terms[label][family] = {k: float(np.mean([getattr(r, k) for r in rs]))
                                        for k in ("total", "pdc", "electrode", "markers")}
        print(json.dumps({"page": page, "alpha": w.alpha, "sigma": w.sigma, "lam": w.lam, "phi_hz": w.phi_hz,
                          "terms": terms, "wall_s": time.perf_counter() - t0}), flush=True)
        results[page] = (w, stats, terms)
    if args.write:
        write_conf(results, args)


def write_conf(results: dict, args) -> None:
    lines = [
        "# Nominal-learning reward (eq. 2.15-2.20), per page size. Schema: tactrl.config.NominalRewardConfig.",
        "# Calibrated by tools/calibrate_flip_reward.py --write (rule: tactrl/rewards/_nominal.py): per page, the warping",
        "# demos' P_dc and electrode terms are -1 each on average, and the aggressive demos' binder drag (the largest any",
        f"# family makes) costs {args.marker_share:g} of their sum. Gamma, Lambda in counts/Hz (eq. 2.17/2.19 as printed), D in mm.",
        f"# Measured ({args.rollouts} rollouts per family, seed {args.seed}) -> mean reward terms with these weights:",
    ]
    for page, (w, stats, terms) in results.items():
        for family, s in stats.items():
            t = terms["calibrated"][family]
            lines.append(f"#   {page:5s} {family:13s} (G1+G2)^2 {s.gamma_sq.mean():.4f}  (L1+L2)^2 {s.lam_sq.mean():.4f}  "
                         f"D {s.binder_mm.mean():5.1f} mm -> R_Pdc {t['pdc']:6.2f}  R_E {t['electrode']:6.2f}  "
                         f"R_markers {t['markers']:6.2f}")
    lines += ["# §2.5.2 printed alpha 0.0075, sigma 0.0125 (large) / 0.05 (small), lambda 2.5: tuned to the real BioTac's",
              "# counts, they make the simulated tactile terms ~1e-3 of the marker term (tactrl/rewards/_nominal.py).",
              "defaults:", "  - nominal_reward_schema", "  - _self_", "",
              f"phi_hz: {next(iter(results.values()))[0].phi_hz:g}              # §2.4.3: BioTac P_dc and electrodes at 100 Hz"]
    for page, (w, _, _) in results.items():
        lines += [f"{page}:", f"  alpha: {w.alpha:.6g}", f"  sigma: {w.sigma:.6g}",
                  f"  lam: {w.lam:.6g}              # per mm of binder displacement"]
    path = ROOT / "conf" / "reward" / "nominal.yaml"
    path.write_text("\n".join(lines) + "\n")
    print(json.dumps({"wrote": str(path)}))


if __name__ == "__main__":
    main()
