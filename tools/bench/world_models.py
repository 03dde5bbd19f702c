"""World-model numbers: training throughput, batch-1 latency, and the time to train at the paper's data scale.

    python tools/bench/world_models.py [--batches 6] [--calls 2000] [--threads 1 2]

Measured on synthetic 260-D sequences (tactrl.models.synthetic_transitions) with the paper's sizes:
- training throughput of the RSSM (50-step sequences/s through SliceSampler + ELBO + Adam), the static model
  (transition pairs/s) and the latent SVGP (transitions/s and 49-transition sequences/s), per thread count;
- latency at batch 1 of one RSSM filter step (``filter_step``: the fused numpy path; reference: the module
  path on a batch of one) and one SVGP mean+variance (``predict``: fused closed form; reference: gpytorch's
  ``likelihood(model(z))``), with ratios;
- the time to train both models at the paper's scale (260 rollouts x 450 steps, §3.4.2; 80 % train, §3.4.2
  3x augmentation; 26 RSSM epochs + 40 SVGP epochs vs 30 static epochs), extrapolated from the measured
  throughput (a fraction of one epoch), as the paper's full runs take hours on two cores.
Prints one JSON line per measurement. Never asserts on times.
"""

from __future__ import annotations

import argparse
import json
import time

import torch

from tactrl.models import EpisodeFrames, LatentSVGP, RSSMWorldModel, StaticVAESVGP, synthetic_transitions

WINDOW = 50
PAPER = {"rollouts": 260, "steps": 450, "train_fraction": 0.8, "augment": 3,
         "rssm_epochs": 26, "static_epochs": 30, "gp_epochs": 40}


def emit(**row) -> None:
    print(json.dumps(row), flush=True)


def _frames(episodes: int = 12) -> EpisodeFrames:
    fr = EpisodeFrames.from_transitions(synthetic_transitions(episodes, 450, seed=0))
    return fr.augmented(True, torch.full((260,), 0.01), 0)


def _timed(step, n: int) -> float:
    """Seconds for ``n`` calls of ``step`` after one warm-up call."""
    step()
    t0 = time.perf_counter()
    for _ in range(n):
        step()
    return time.perf_counter() - t0


def rssm_throughput(frames: EpisodeFrames, batch: int, batches: int) -> float:
    torch.manual_seed(0)
    model = RSSMWorldModel()
    model.set_data_stats(torch.zeros(260), torch.ones(260), torch.full((2,), 0.03))
    buf = frames.sequence_buffer(WINDOW, batch)
    opt = torch.optim.Adam(model.parameters(), 5e-4)

    def one():
        loss = model.elbo_terms(buf.sample().reshape(batch, WINDOW))["loss"]
        opt.zero_grad()
        loss.backward()
        opt.step()

    return batches * batch / _timed(one, batches)


def static_throughput(frames: EpisodeFrames, batch: int, batches: int) -> float:
    torch.manual_seed(0)
    model = StaticVAESVGP()
    pairs = frames.pair_starts()
    obs, first = frames.frames["observation"], pairs[:2000]
    model.init_gp(obs[first], obs[first + 1], frames.frames["action"][first + 1])
    opt = torch.optim.Adam(model.parameters(), 5e-4)

    def one():
        idx = pairs[torch.randint(pairs.numel(), (batch,))]
        loss = model.elbo_terms(frames.windows(idx, 2), num_data=pairs.numel())["loss"]
        opt.zero_grad()
        loss.backward()
        opt.step()

    return batches * batch / _timed(one, batches)


def svgp_throughput(batch: int, batches: int) -> float:
    import gpytorch

    torch.manual_seed(0)
    gp = LatentSVGP(2, 2, 100).double()
    n = 50_000
    x, u = torch.randn(n, 2, dtype=torch.float64), torch.randn(n, 2, dtype=torch.float64)
    y = 0.05 * torch.randn(n, 2, dtype=torch.float64)
    mll = gpytorch.mlls.VariationalELBO(gp.likelihood, gp.model, num_data=n)
    opt = torch.optim.Adam(gp.parameters(), 5e-3)

    def one():
        idx = torch.randint(n, (batch,))
        loss = -mll(gp(x[idx], u[idx]), y[idx])
        opt.zero_grad()
        loss.backward()
        opt.step()

    return batches * batch / _timed(one, batches)


def _per_call_us(fn, calls: int) -> tuple[float, float]:
    """Wall and CPU (process) microseconds per call; on a shared, loaded machine the CPU time is the cost of
    the call itself, the wall time includes waiting for a core."""
    c0 = time.process_time()
    wall = _timed(fn, calls) / calls * 1e6
    return wall, (time.process_time() - c0) / (calls + 1) * 1e6


def latencies(calls: int) -> None:
    torch.manual_seed(0)
    model = RSSMWorldModel().eval()
    obs, act = torch.randn(260), 0.03 * torch.randn(2)
    state, state1 = model.init_filter(), model.init_filter((1,))
    fused, fused_cpu = _per_call_us(lambda: model.filter_step(state, obs, act), calls)
    module, module_cpu = _per_call_us(lambda: model.filter_step(state1, obs[None], act[None]), calls)
    emit(figure="rssm_filter_step_latency_batch1", unit="us", value=fused, cpu_us=fused_cpu, reference=module,
         reference_cpu_us=module_cpu, reference_name="module path (batch of one)", ratio=module / fused,
         goal_us=200)
    gp = LatentSVGP(2, 2, 100).double().eval()
    x, u = torch.zeros(1, 2, dtype=torch.float64), torch.zeros(1, 2, dtype=torch.float64)
    fast, fast_cpu = _per_call_us(lambda: gp.predict(x, u), calls)
    slow, slow_cpu = _per_call_us(lambda: gp.predict_gpytorch(x, u), max(calls // 10, 20))
    emit(figure="svgp_mean_var_latency_batch1", unit="us", value=fast, cpu_us=fast_cpu, reference=slow,
         reference_cpu_us=slow_cpu, reference_name="gpytorch likelihood(model(z))", ratio=slow / fast, goal_us=500,
         inducing=100)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--batches", type=int, default=6, help="timed training batches per model and thread count")
    ap.add_argument("--calls", type=int, default=2000, help="timed batch-1 calls per latency figure")
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--rssm-batch", type=int, default=32)
    ap.add_argument("--static-batch", type=int, default=256)
    ap.add_argument("--gp-batch", type=int, default=512)
    args = ap.parse_args()
    frames = _frames()
    rates = {}
    for th in args.threads:
        torch.set_num_threads(th)
        r = rssm_throughput(frames, args.rssm_batch, args.batches)
        s = static_throughput(frames, args.static_batch, args.batches)
        g = svgp_throughput(args.gp_batch, args.batches * 4)
        rates[th] = (r, s, g)
        emit(figure="rssm_train_throughput", unit="sequences/s", value=r, threads=th, batch=args.rssm_batch,
             sequence_frames=WINDOW)
        emit(figure="static_train_throughput", unit="pairs/s", value=s, threads=th, batch=args.static_batch)
        emit(figure="svgp_train_throughput", unit="transitions/s", value=g, sequences_per_s=g / (WINDOW - 1),
             threads=th, batch=args.gp_batch, inducing=100)
    torch.set_num_threads(1)
    latencies(args.calls)
    # paper scale (§3.4.2): windows at every step of each training rollout, 3x augmentation
    train_eps = round(PAPER["rollouts"] * PAPER["train_fraction"])
    frames_per_ep = PAPER["steps"] + 1
    windows = train_eps * (frames_per_ep - WINDOW + 1) * PAPER["augment"]
    pairs = train_eps * PAPER["steps"] * PAPER["augment"]
    transitions = train_eps * (frames_per_ep // WINDOW) * (WINDOW - 1) * PAPER["augment"]
    for th, (r, s, g) in rates.items():
        rssm_h = PAPER["rssm_epochs"] * windows / r / 3600
        gp_h = PAPER["gp_epochs"] * transitions / g / 3600
        static_h = PAPER["static_epochs"] * pairs / s / 3600
        emit(figure="paper_scale_train_time", unit="h", model="rssm+svgp", value=rssm_h + gp_h, rssm_h=rssm_h,
             svgp_h=gp_h, threads=th, windows_per_epoch=windows, transitions_per_epoch=transitions,
             note="extrapolated from the measured throughput (a fraction of one epoch)")
        emit(figure="paper_scale_train_time", unit="h", model="static", value=static_h, threads=th,
             pairs_per_epoch=pairs, note="extrapolated from the measured throughput (a fraction of one epoch)")


if __name__ == "__main__":
    main()
