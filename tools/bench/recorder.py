"""Recorder throughput: payload MB/s vs mcap's own writer on the same messages; collection with it on vs off.

    python tools/bench/recorder.py [--episodes 4] [--steps 450] [--repeats 3]

(a) ``Recorder.write`` of Collector batches from the cable world (all keys, and the marker field alone),
    and of a synthetic BioTac-like stream with 2200 Hz P_ac sub-samples, payload MB/s (encoded message bytes per wall second, file
    closed), against ``mcap.writer.Writer`` adding the very messages the Recorder produced (read back
    from its file), with the same chunk size and compression, in the same run;
(b) ``collect_episodes`` steps/s with the recorder hook on vs off (same seed; best of ``--repeats``,
    alternating), and the overhead ``1 - on/off``.
Goals (issue 4): >= 50 MB/s, <= 5 % collection overhead. One JSON line per measurement; never asserts.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import torch
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer
from tensordict import TensorDict

from tactrl.data import collect_episodes
from tactrl.envs import CableEnv, CableWorldParams
from tactrl.policies import RandomSectorPolicy
from tactrl.record import Recorder


def cable_batch(episodes: int, steps: int) -> TensorDict:
    batches = []
    collect_episodes(lambda: CableEnv(world=CableWorldParams(episode_steps=steps)), RandomSectorPolicy(seed=0),
                     episodes=episodes, episode_steps=steps, step_s=0.2, hooks=[batches.append], progress=False,
                     seed=0)
    return torch.cat(batches)


def biotac_batch(episodes: int, steps: int) -> tuple[TensorDict, dict]:
    g = torch.Generator().manual_seed(0)
    n, T = episodes, steps
    t = (torch.arange(T + 1, dtype=torch.float64) * 0.01).expand(n, T + 1)[..., None]

    def state(*shape):
        return torch.randn(n, T + 1, *shape, generator=g)

    leaves = {("tactile", "pac"): state(2, 22), ("tactile", "pdc"): state(2), ("tactile", "electrodes"): state(2, 19),
              ("joints", "pos"): state(3), ("joints", "vel"): state(3), ("time", "sim"): t}
    done = torch.zeros(n, T + 1, 1, dtype=torch.bool)
    done[:, -1] = True
    leaves[("done",)] = done
    td = TensorDict({"action": torch.randn(n, T, 3, generator=g), "next": {"reward": torch.randn(n, T, 1, generator=g)}},
                    [n, T])
    for k, v in leaves.items():
        td.set(k, v[:, :-1])
        td.set(("next", *k), v[:, 1:])
    return td, {"tactile/pac": {"axis": -1, "rate_hz": 2200.0}}


def time_recorder(td: TensorDict, path: Path, multirate: dict | None) -> tuple[float, int, int]:
    t0 = time.perf_counter()
    with Recorder(path, multirate=multirate, handle_signals=False) as rec:
        rec.write(td)
    dt = time.perf_counter() - t0
    return dt, rec.stats.payload_bytes, rec.stats.messages


def time_raw_writer(src: Path, dst: Path) -> tuple[float, int]:
    with open(src, "rb") as f:
        r = make_reader(f)
        summary = r.get_summary()
        msgs = [(m.channel_id, m.log_time, m.data) for _, _, m in r.iter_messages(log_time_order=False)]
    payload = sum(len(d) for _, _, d in msgs)
    t0 = time.perf_counter()
    with open(dst, "wb") as fh:
        w = Writer(fh, chunk_size=64 * 1024, compression=CompressionType.ZSTD)
        w.start()
        ids = {s.id: w.register_schema(s.name, s.encoding, s.data) for s in summary.schemas.values()}
        for c in summary.channels.values():
            w.register_channel(c.topic, c.message_encoding, ids[c.schema_id], c.metadata)
        for cid, t, data in msgs:
            w.add_message(cid, t, data, t)
        w.finish()
    return time.perf_counter() - t0, payload


def collection(steps: int, episodes: int, record_to: Path | None) -> float:
    hooks, rec = [], None
    if record_to is not None:
        rec = Recorder(record_to, handle_signals=False)
        hooks = [rec.write]
    t0 = time.perf_counter()
    stats = collect_episodes(lambda: CableEnv(world=CableWorldParams(episode_steps=steps)), RandomSectorPolicy(seed=0),
                             episodes=episodes, episode_steps=steps, step_s=0.2, hooks=hooks, progress=False, seed=0)
    if rec is not None:
        rec.close()
    return stats.pairs / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", type=int, default=4)
    ap.add_argument("--steps", type=int, default=450)
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        cable = cable_batch(a.episodes, a.steps)
        # the marker field alone: 1 kB messages, where payload bytes rather than mcap's per-message cost dominate
        fields = [("tactile", "markers"), ("time", "sim"), ("done",)]
        markers = cable.select(*fields, *(("next", *k) for k in fields))
        datasets = [("cable", cable, None), ("cable_markers_only", markers, None),
                    ("biotac_synthetic", *biotac_batch(a.episodes, a.steps * 20))]
        for name, td, mr in datasets:
            best_rec, best_raw = float("inf"), float("inf")
            for _ in range(a.repeats):
                dt, payload, n_msgs = time_recorder(td, tmp / f"{name}.mcap", mr)
                raw_dt, raw_payload = time_raw_writer(tmp / f"{name}.mcap", tmp / f"{name}_raw.mcap")
                best_rec, best_raw = min(best_rec, dt), min(best_raw, raw_dt)
            assert raw_payload == payload  # the same messages
            rec_mb, raw_mb = payload / best_rec / 1e6, payload / best_raw / 1e6
            print(json.dumps({"figure": "recorder_payload_throughput", "data": name, "value": round(rec_mb, 2),
                              "unit": "MB/s", "reference": round(raw_mb, 2), "reference_name": "mcap.writer.Writer",
                              "ratio": round(rec_mb / raw_mb, 3), "goal": ">= 50 MB/s", "messages": n_msgs,
                              "payload_mb": round(payload / 1e6, 3), "bytes_per_message": round(payload / n_msgs, 1),
                              "file_mb": round((tmp / f"{name}.mcap").stat().st_size / 1e6, 3)}), flush=True)
        off, on = 0.0, 0.0
        for i in range(a.repeats):
            off = max(off, collection(a.steps, a.episodes, None))
            on = max(on, collection(a.steps, a.episodes, tmp / f"collect{i}.mcap"))
        print(json.dumps({"figure": "collection_throughput_recorder_on", "value": round(on, 1), "unit": "steps/s",
                          "reference": round(off, 1), "reference_name": "recorder off", "ratio": round(on / off, 4),
                          "overhead": round(1 - on / off, 4), "goal": "overhead <= 0.05",
                          "episodes": a.episodes, "steps": a.steps}), flush=True)


if __name__ == "__main__":
    main()
