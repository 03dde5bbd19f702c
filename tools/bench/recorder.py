"""Recorder throughput, before (mcap's Python writer) and after (foxglove-sdk), and the bare writers.

    python tools/bench/recorder.py [--episodes 4] [--steps 450] [--repeats 3]

(a) ``Recorder.write`` of Collector batches from the cable world (all keys, and the marker field alone),
    and of a synthetic BioTac-like stream with 2200 Hz P_ac sub-samples: messages/s and payload MB/s
    (encoded message bytes per wall second, file closed) for the Recorder on foxglove-sdk (now) and on
    ``mcap.writer.Writer`` (before: the same Recorder with its writer swapped back, :class:`McapSink`), and
    for both bare writers adding the very messages the Recorder produced (read back from its file), same
    chunk size and compression, same run;
(b) ``collect_episodes`` steps/s with the recorder hook on vs off (same seed; best of ``--repeats``,
    alternating), the overhead ``1 - on/off``, and the share of the recording runs' wall time spent inside
    ``Recorder.write``/``close`` (timed in those runs: the ratio of two best-ofs moves by several per cent
    with the machine's load, the share much less).
Every figure comes twice: per wall second (``value``, ``reference``) and per CPU second of this process, all
its threads (``cpu_value``, ``cpu_reference``; foxglove-sdk compresses on a thread of its own): on a shared,
loaded machine the wall clock mostly measures the other processes, the CPU seconds what the code costs.
Goals (issue 10): >= 50 MB/s on the cable data, <= 5 % collection overhead. One JSON line per measurement.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer
from tensordict import TensorDict

from tactrl.data import collect_episodes
from tactrl.envs import CableEnv, CableWorldParams
from tactrl.policies import RandomSectorPolicy
from tactrl.record import Recorder
from tactrl.record._schema import SCHEMA_DATA


class McapSink:
    """The writer the Recorder used before issue 10: mcap's Python ``Writer`` on a write-through file."""

    def __init__(self, path, chunk_size, compression, crc, chunked, live):
        self.fh = open(path, "wb", buffering=0)
        comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}[compression]
        self.w = Writer(self.fh, chunk_size=chunk_size, compression=comp, use_chunking=chunked, enable_crcs=crc)
        self.w.start(profile="", library="tactrl bench (mcap writer)")
        self.schemas = {}

    def channel(self, topic, schema, metadata):
        if schema not in self.schemas:
            self.schemas[schema] = self.w.register_schema(schema, "protobuf", SCHEMA_DATA)
        cid, add = self.w.register_channel(topic, "protobuf", self.schemas[schema], metadata), self.w.add_message
        return lambda data, t: add(cid, t, data, t)

    def metadata(self, name, values):
        self.w.add_metadata(name, values)

    def attach(self, name, media_type, data):
        now = time.time_ns()
        self.w.add_attachment(now, now, name, media_type, data)

    def flush(self):
        self.w.flush()

    def close(self):
        self.w.finish()
        self.fh.close()


class BeforeRecorder(Recorder):
    def _open_sink(self, chunk_size, compression, crc, chunked, live):
        return McapSink(self.path, chunk_size, compression, crc, chunked, live)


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


def clock() -> np.ndarray:
    """(wall, CPU) seconds: ``perf_counter`` and this process's CPU time over all its threads."""
    return np.array([time.perf_counter(), time.process_time()])


def time_recorder(cls, td: TensorDict, path: Path, multirate: dict | None) -> tuple[np.ndarray, int, int]:
    t0 = clock()
    with cls(path, multirate=multirate, handle_signals=False, overwrite=True) as rec:
        rec.write(td)
    return clock() - t0, rec.stats.payload_bytes, rec.stats.messages


def time_bare_writers(src: Path, dst: Path) -> tuple[np.ndarray, np.ndarray, int]:
    """(wall, CPU) seconds for mcap's Writer and for foxglove-sdk to write ``src``'s messages (same chunking, zstd;
    mcap's Writer has no level option: zstandard's default, 3)."""
    import foxglove
    from foxglove.mcap import MCAPCompression, MCAPWriteOptions

    with open(src, "rb") as f:
        r = make_reader(f)
        summary = r.get_summary()
        msgs = [(m.channel_id, m.log_time, m.data) for _, _, m in r.iter_messages(log_time_order=False)]
    t0 = clock()
    with open(dst, "wb") as fh:
        w = Writer(fh, chunk_size=64 * 1024, compression=CompressionType.ZSTD)
        w.start()
        ids = {s.id: w.register_schema(s.name, s.encoding, s.data) for s in summary.schemas.values()}
        for c in summary.channels.values():
            w.register_channel(c.topic, c.message_encoding, ids[c.schema_id], c.metadata)
        for cid, t, data in msgs:
            w.add_message(cid, t, data, t)
        w.finish()
    t_mcap = clock() - t0
    dst.unlink()
    t0 = clock()
    ctx = foxglove.Context()
    writer = foxglove.open_mcap(dst, context=ctx, writer_options=MCAPWriteOptions(  # the Recorder's zstd options
        chunk_size=64 * 1024, compression=MCAPCompression.Zstd, compression_level=1, compression_threads=0))
    logs = {c.id: foxglove.Channel(c.topic, schema=foxglove.Schema(
        name=summary.schemas[c.schema_id].name, encoding="protobuf", data=summary.schemas[c.schema_id].data),
        message_encoding="protobuf", context=ctx, metadata=c.metadata).base.log for c in summary.channels.values()}
    for cid, t, data in msgs:
        logs[cid](data, t)
    writer.close()
    t_fox = clock() - t0
    dst.unlink()
    return t_mcap, t_fox, sum(len(d) for _, _, d in msgs)


def collection(steps: int, episodes: int, record_to: Path | None, cls=Recorder) -> tuple[np.ndarray, float]:
    """Steps per (wall, CPU) second of a collection recording to ``record_to`` (None: no recorder), and the
    share of its wall time spent inside the recorder's ``write`` and ``close`` calls."""
    hooks, rec, inside = [], None, [0.0]
    if record_to is not None:
        rec = cls(record_to, handle_signals=False)

        def write(td: TensorDict) -> None:
            t = time.perf_counter()
            rec.write(td)
            inside[0] += time.perf_counter() - t

        hooks = [write]
    t0 = clock()
    stats = collect_episodes(lambda: CableEnv(world=CableWorldParams(episode_steps=steps)), RandomSectorPolicy(seed=0),
                             episodes=episodes, episode_steps=steps, step_s=0.2, hooks=hooks, progress=False, seed=0)
    if rec is not None:
        t = time.perf_counter()
        rec.close()
        inside[0] += time.perf_counter() - t
    dt = clock() - t0
    return stats.pairs / dt, inside[0] / dt[0]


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
            best = {k: np.full(2, np.inf) for k in ("after", "before", "mcap", "foxglove")}  # (wall, CPU) s
            for _ in range(a.repeats):  # alternating, side by side
                dt, payload, n_msgs = time_recorder(Recorder, td, tmp / f"{name}.mcap", mr)
                best["after"] = np.minimum(best["after"], dt)
                dt_b, payload_b, _ = time_recorder(BeforeRecorder, td, tmp / f"{name}_before.mcap", mr)
                best["before"] = np.minimum(best["before"], dt_b)
                t_mcap, t_fox, raw_payload = time_bare_writers(tmp / f"{name}.mcap", tmp / f"{name}_raw.mcap")
                best["mcap"], best["foxglove"] = np.minimum(best["mcap"], t_mcap), np.minimum(best["foxglove"], t_fox)
            assert raw_payload == payload == payload_b  # the same messages
            for which, ref in (("after", "before"), ("foxglove", "mcap")):
                (v, cv), (r, cr) = payload / best[which] / 1e6, payload / best[ref] / 1e6
                print(json.dumps({
                    "figure": "recorder_payload_throughput" if which == "after" else "bare_writer_throughput",
                    "data": name, "value": round(v, 2), "unit": "MB/s", "messages_per_s": round(n_msgs / best[which][0]),
                    "reference": round(r, 2), "reference_messages_per_s": round(n_msgs / best[ref][0]),
                    "cpu_value": round(cv, 2), "cpu_reference": round(cr, 2), "cpu_ratio": round(cv / cr, 3),
                    "cpu_us_per_message": round(best[which][1] / n_msgs * 1e6, 2),
                    "reference_cpu_us_per_message": round(best[ref][1] / n_msgs * 1e6, 2),
                    "reference_name": "Recorder on mcap.writer.Writer (before)" if ref == "before" else "mcap.writer.Writer",
                    "name": "Recorder on foxglove-sdk (after)" if which == "after" else "foxglove-sdk open_mcap",
                    "ratio": round(v / r, 3), "goal": ">= 50 MB/s (cable)", "messages": n_msgs,
                    "payload_mb": round(payload / 1e6, 3), "bytes_per_message": round(payload / n_msgs, 1),
                    "file_mb": round((tmp / f"{name}.mcap").stat().st_size / 1e6, 3)}), flush=True)
        runs = {"off": [], "after": [], "before": []}
        for i in range(a.repeats):
            runs["off"].append(collection(a.steps, a.episodes, None))
            runs["after"].append(collection(a.steps, a.episodes, tmp / f"collect{i}.mcap"))
            runs["before"].append(collection(a.steps, a.episodes, tmp / f"collect_before{i}.mcap", BeforeRecorder))
        shares = {k: [share for _, share in v] for k, v in runs.items()}
        runs = {k: [rate for rate, _ in v] for k, v in runs.items()}
        off = np.max(runs["off"], axis=0)  # best (wall, CPU) steps per second
        for which in ("after", "before"):
            on = np.max(runs[which], axis=0)
            print(json.dumps({"figure": "collection_throughput_recorder_on", "recorder": which, "value": round(on[0], 1),
                              "unit": "steps/s", "reference": round(off[0], 1), "reference_name": "recorder off",
                              "ratio": round(on[0] / off[0], 4), "overhead": round(1 - on[0] / off[0], 4),
                              "cpu_value": round(on[1], 1), "cpu_reference": round(off[1], 1),
                              "cpu_overhead": round(1 - on[1] / off[1], 4), "goal": "overhead <= 0.05",
                              # measured inside the very runs: less exposed to the machine's load than the ratio
                              "recorder_share_median": round(float(np.median(shares[which])), 4),
                              "recorder_shares": [round(x, 4) for x in shares[which]],
                              "episodes": a.episodes, "steps": a.steps,
                              "repeats": {k: [round(float(x[0]), 1) for x in v] for k, v in runs.items()},
                              "cpu_repeats": {k: [round(float(x[1]), 1) for x in v] for k, v in runs.items()}}), flush=True)

if __name__ == "__main__":
    main()
