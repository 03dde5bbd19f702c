"""Episodes as frames: buffer rows -> frames, split by episode, §3.4.2 augmentation, windows, statistics.

Frame convention (CONTRACTS.md, models -> planning). Frame ``k`` of an episode holds

- ``"observation"`` ``[260]``: o_k, the marker field (mm); ``k = 0`` is the reset frame;
- ``"action"`` ``[2]``: u_{k-1}, the action applied *before* o_k was seen (m/s); zero at ``k = 0``;
- ``("state", name)`` ``[1]`` (when the source has them): privileged truth at o_k, for plots only;
- ``("collector","traj_ids")``: the episode id, ``("frame","step")``: ``k``.

A collect-buffer (or McapDataset) row is a transition (o_t, u_t, ("next", o_{t+1})); an episode of T rows
becomes T + 1 frames: ``observation = [o_0, o_1..o_T]``, ``action = [0, u_0..u_{T-1}]``. A window of
W consecutive frames is exactly what :meth:`RSSMWorldModel.filter` takes, and frame pairs (k, k+1) are the
static model's transitions (o_k, u_k = action[k+1], o_{k+1}).

Reversal (§3.4.2 "we also reversed the data sequences"). Reversed frames are o'_k = o_{T-k}. The step
o'_{k-1} -> o'_k undoes the forward step o_{T-k} -> o_{T-k+1}, whose action u_{T-k} is frame ``T-k+1``'s
``action``; a velocity-commanded gripper undoes it (to first order) with the opposite velocity, so
``action'[k] = -action[T-k+1]`` for k >= 1 and ``action'[0] = 0`` (the reversed episode starts there).
Observation and action therefore stay paired as "the action applied before this frame". This is exact
for a quasi-static, memoryless sensor and approximate otherwise: reversed gel relaxation runs backwards
in time and a workspace projection is not undone by the negated command (``augment.reverse=false``
turns reversal off).

Noise injection (§3.4.2): each marker component gets zero-mean Gaussian noise with a per-dimension std.
The paper measured it from 30 s at rest; a buffer has no rest period, so by default it is estimated
from the data as the robust std of second differences within episodes (:func:`estimate_noise_std`),
which white tracking noise dominates at 5 Hz while smooth motion contributes little.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import LazyTensorStorage, SliceSampler, TensorDictReplayBuffer

from ._errors import ModelError

TRAJ_KEY = ("collector", "traj_ids")
STEP_KEY = ("frame", "step")
SOURCE_KEY = ("frame", "episode")  # the episode id in the source data (kept through augmentation)
STATE_NAMES = ("cable_length", "cable_angle", "cable_tension")


@dataclass
class EpisodeFrames:
    """Whole episodes as contiguous frames (see the module docstring for the convention).

    Attributes:
        frames: ``[N]`` TensorDict of all frames, episode after episode.
        starts, lengths: ``[E]`` first frame and frame count of each episode.
    """

    frames: TensorDict
    starts: torch.Tensor
    lengths: torch.Tensor

    # ---- construction -------------------------------------------------------------------------------------
    @classmethod
    def from_transitions(cls, rows: TensorDictBase, *, action_key: str | tuple[str, ...] = "action",
                         obs_dim: int | None = None, action_dim: int | None = None,
                         source: str = "data") -> EpisodeFrames:
        """Frames from flat transition rows ``[N]`` (a collect buffer's ``buffer[:]`` or a McapDataset).

        ``action_key``: the row's action u_t, ``"action"`` (the command) by default; another key the env writes
        after each step (``"safety/applied_action"``, the executed velocity) is read from under ``"next"``.

        Rows of one episode must be contiguous (as the Collector and McapDataset write them); episodes are
        runs of equal ``("collector","traj_ids")``. Raises :class:`ModelError` on a missing key, a size
        other than ``obs_dim``/``action_dim``, or a non-finite observation or action (naming episode, step).
        """
        keys = set(rows.keys(include_nested=True, leaves_only=True))
        action_key = _key(action_key)
        if action_key != "action" and ("next", *_tuple(action_key)) in keys:
            # what the env reports after a step (("safety","applied_action"): the executed velocity) sits under
            # "next" in the row of that step; the root copy belongs to the step before
            action_key = ("next", *_tuple(action_key))
        for k in ("observation", ("next", "observation"), action_key, TRAJ_KEY):
            if k not in keys:
                raise ModelError(f"{source} has no {_name(k)!r} key (has {sorted(map(_name, keys))[:12]}...)",
                                 key=_name(k))
        obs = rows.get("observation").float()
        nxt = rows.get(("next", "observation")).float()
        act = rows.get(action_key).float()
        traj = rows.get(TRAJ_KEY).reshape(-1).long()
        if obs.ndim != 2 or nxt.shape != obs.shape:
            raise ModelError(f"{source}: observation must be [N, D] in every row, got {tuple(obs.shape)}",
                             key="observation")
        if obs_dim is not None and obs.shape[-1] != obs_dim:
            raise ModelError(f"{source} has observations of size {obs.shape[-1]}, the model expects "
                             f"obs_dim={obs_dim}", key="observation")
        if act.ndim != 2 or act.shape[0] != obs.shape[0]:
            raise ModelError(f"{source}: {_name(action_key)} must be [N, A], got {tuple(act.shape)}",
                             key=_name(action_key))
        if action_dim is not None and act.shape[-1] != action_dim:
            raise ModelError(f"{source} has actions of size {act.shape[-1]}, the model expects "
                             f"action_dim={action_dim}", key=_name(action_key))
        if obs.shape[0] == 0:
            raise ModelError(f"{source} holds no transitions")
        # episodes: runs of equal traj id
        change = torch.ones(traj.shape[0], dtype=torch.bool)
        change[1:] = traj[1:] != traj[:-1]
        row_starts = torch.nonzero(change).reshape(-1)
        row_lengths = torch.diff(torch.cat([row_starts, torch.tensor([traj.shape[0]])]))
        ep_ids = traj[row_starts]
        row_step = torch.arange(traj.shape[0]) - torch.repeat_interleave(row_starts, row_lengths)
        row_ep = torch.repeat_interleave(ep_ids, row_lengths)
        for name, values, step_offset in (("observation", obs, 0), (("next", "observation"), nxt, 1),
                                          (action_key, act, 0)):
            bad = ~torch.isfinite(values).all(-1)
            if bad.any():
                i = int(torch.nonzero(bad)[0])
                raise ModelError(f"non-finite {_name(name)} in {source} ({int(bad.sum())} row(s) affected; "
                                 f"first at row {i})", key=_name(name), episode=int(row_ep[i]),
                                 step=int(row_step[i]) + step_offset)
        # frames: per episode [o_0, next o_*], actions [0, u_*]
        f_lengths = row_lengths + 1
        f_starts = torch.cumsum(f_lengths, 0) - f_lengths
        total = int(f_lengths.sum())
        f_obs = torch.empty(total, obs.shape[-1])
        f_act = torch.zeros(total, act.shape[-1])
        first = f_starts
        body = torch.arange(total)[~torch.isin(torch.arange(total), first)]  # frames 1..T of every episode
        f_obs[first] = obs[row_starts]
        f_obs[body] = nxt
        f_act[body] = act
        frame_ep = torch.repeat_interleave(ep_ids, f_lengths)
        frame_step = torch.arange(total) - torch.repeat_interleave(f_starts, f_lengths)
        frames = TensorDict({"observation": f_obs, "action": f_act, "collector": {"traj_ids": frame_ep},
                             "frame": {"step": frame_step, "episode": frame_ep.clone()}}, batch_size=[total])
        state = {}
        for name in STATE_NAMES:
            if ("state", name) in keys and ("next", "state", name) in keys:
                s = torch.empty(total, 1)
                s[first] = rows.get(("state", name)).float().reshape(-1, 1)[row_starts]
                s[body] = rows.get(("next", "state", name)).float().reshape(-1, 1)
                state[name] = s
        if state:
            frames.set("state", TensorDict(state, batch_size=[total]))
        return cls(frames, f_starts, f_lengths)

    @classmethod
    def cat(cls, parts: Sequence[EpisodeFrames]) -> EpisodeFrames:
        """Episodes of ``parts`` one after another, with trajectory ids renumbered ``0..E-1``."""
        frames = torch.cat([p.frames for p in parts], 0)
        lengths = torch.cat([p.lengths for p in parts])
        starts = torch.cumsum(lengths, 0) - lengths
        out = cls(frames, starts, lengths)
        out._renumber()
        return out

    def _renumber(self) -> None:
        ids = torch.repeat_interleave(torch.arange(self.num_episodes), self.lengths)
        self.frames.set(TRAJ_KEY, ids)

    # ---- views --------------------------------------------------------------------------------------------
    @property
    def num_episodes(self) -> int:
        return int(self.starts.shape[0])

    def __len__(self) -> int:
        return int(self.frames.shape[0])

    @property
    def obs_dim(self) -> int:
        return int(self.frames.get("observation").shape[-1])

    @property
    def action_dim(self) -> int:
        return int(self.frames.get("action").shape[-1])

    @property
    def has_state(self) -> bool:
        return "state" in self.frames.keys()

    def episode(self, i: int) -> TensorDict:
        s, n = int(self.starts[i]), int(self.lengths[i])
        return self.frames[s:s + n]

    def select(self, episodes: Sequence[int] | torch.Tensor) -> EpisodeFrames:
        """The listed episodes (indices into this set), in that order."""
        idx = torch.as_tensor(episodes, dtype=torch.long).reshape(-1)
        if idx.numel() == 0:
            raise ModelError("no episodes selected")
        rows = torch.cat([torch.arange(int(self.starts[i]), int(self.starts[i] + self.lengths[i])) for i in idx])
        lengths = self.lengths[idx].clone()
        return EpisodeFrames(self.frames[rows], torch.cumsum(lengths, 0) - lengths, lengths)

    def split(self, val_fraction: float, seed: int = 0) -> tuple[EpisodeFrames, EpisodeFrames]:
        """Train and validation sets by whole episodes (never by step), drawn with ``seed``.

        At least one episode goes to each side; ``val_fraction`` must lie in (0, 1).
        """
        if not 0.0 < val_fraction < 1.0:
            raise ModelError(f"must lie in (0, 1), got {val_fraction}", key="data.val_fraction")
        if self.num_episodes < 2:
            raise ModelError(f"a train/validation split by episode needs >= 2 episodes, the data holds "
                             f"{self.num_episodes}", key="data.val_fraction")
        g = torch.Generator().manual_seed(int(seed))
        perm = torch.randperm(self.num_episodes, generator=g)
        n_val = min(max(1, round(val_fraction * self.num_episodes)), self.num_episodes - 1)
        val, train = perm[:n_val].sort().values, perm[n_val:].sort().values
        return self.select(train), self.select(val)

    def require_window(self, window: int, key: str = "data.window") -> None:
        """Raise unless at least one episode holds ``window`` frames."""
        if window < 2:
            raise ModelError(f"a window needs >= 2 frames, got {window}", key=key)
        longest = int(self.lengths.max()) if self.num_episodes else 0
        if longest < window:
            raise ModelError(f"the data's longest episode has {longest} frames ({max(longest - 1, 0)} steps), "
                             f"fewer than one window of {window} frames", key=key)

    def window_starts(self, window: int, stride: int = 1) -> torch.Tensor:
        """Frame indices ``[K]`` where a ``window``-frame window inside one episode starts (every ``stride``)."""
        out = []
        for s, n in zip(self.starts.tolist(), self.lengths.tolist()):
            if n >= window:
                out.append(torch.arange(s, s + n - window + 1, stride))
        return torch.cat(out) if out else torch.zeros(0, dtype=torch.long)

    def windows(self, starts: torch.Tensor, window: int) -> TensorDict:
        """Frames of the windows starting at ``starts`` ``[K]``: a TensorDict ``[K, window]``."""
        idx = starts.reshape(-1, 1) + torch.arange(window)
        return self.frames[idx.reshape(-1)].reshape(idx.shape[0], window)

    def pair_starts(self) -> torch.Tensor:
        """Frame indices ``[P]`` ``k`` whose frame ``k+1`` is in the same episode (the static model's transitions)."""
        return self.window_starts(2)

    # ---- augmentation (§3.4.2) ----------------------------------------------------------------------------
    def reversed(self) -> EpisodeFrames:
        """Every episode reversed in time, with actions negated and re-paired (see the module docstring)."""
        parts = []
        for i in range(self.num_episodes):
            ep = self.episode(i)
            rev = ep.flip(0).clone()
            act = ep.get("action")
            new = torch.zeros_like(act)
            new[1:] = -act.flip(0)[:-1]  # action'[k] = -action[T-k+1], k >= 1
            rev.set("action", new)
            rev.set(STEP_KEY, ep.get(STEP_KEY).clone())
            parts.append(rev)
        frames = torch.cat(parts, 0)
        return EpisodeFrames(frames, self.starts.clone(), self.lengths.clone())

    def noisy(self, std: torch.Tensor, generator: torch.Generator) -> EpisodeFrames:
        """A copy with zero-mean Gaussian noise of per-dimension ``std`` ``[D]`` (mm) on every observation."""
        frames = self.frames.clone()
        obs = frames.get("observation")
        noise = torch.randn(obs.shape, generator=generator) * std.to(obs.dtype)
        frames.set("observation", obs + noise)
        return EpisodeFrames(frames, self.starts.clone(), self.lengths.clone())

    def augmented(self, reverse: bool, noise_std: torch.Tensor | None, seed: int) -> EpisodeFrames:
        """§3.4.2: the episodes, plus their reversed copies, plus noise-injected copies of the originals
        (up to 3x the data; ``seed`` draws the noise)."""
        parts = [self]
        if reverse:
            parts.append(self.reversed())
        if noise_std is not None:
            parts.append(self.noisy(noise_std, torch.Generator().manual_seed(int(seed) + 7919)))
        return EpisodeFrames.cat(parts)

    # ---- sampling -----------------------------------------------------------------------------------------
    def sequence_buffer(self, window: int, batch_sequences: int) -> TensorDictReplayBuffer:
        """A TorchRL buffer over these frames whose :class:`SliceSampler` yields ``[batch_sequences * window]``
        frames: ``batch_sequences`` windows of ``window`` frames, each inside one episode."""
        self.require_window(window)
        storage = LazyTensorStorage(len(self))
        sampler = SliceSampler(slice_len=window, traj_key=TRAJ_KEY, strict_length=True, cache_values=True)
        buf = TensorDictReplayBuffer(storage=storage, sampler=sampler, batch_size=batch_sequences * window)
        buf.extend(self.frames)
        return buf


def estimate_noise_std(data: EpisodeFrames, floor: float = 1e-6) -> torch.Tensor:
    """Per-dimension observation noise std ``[D]`` (mm): 1.4826 median |second difference| / sqrt(6).

    For white noise of std s the second difference o_{k+1} - 2 o_k + o_{k-1} has std sqrt(6) s; the median
    makes the estimate robust to the few frames where the commanded direction changes.
    """
    d2 = []
    for i in range(data.num_episodes):
        o = data.episode(i).get("observation")
        if o.shape[0] >= 3:
            d2.append(o[2:] - 2 * o[1:-1] + o[:-2])
    if not d2:
        return torch.full((data.obs_dim,), floor)
    d = torch.cat(d2).abs()
    return (1.4826 * d.median(0).values / math.sqrt(6.0)).clamp_min(floor)


def observation_stats(data: EpisodeFrames, rel_floor: float = 1e-3) -> tuple[torch.Tensor, torch.Tensor]:
    """Mean and std ``[D]`` of the observations; a std below ``rel_floor`` times the largest is raised to it."""
    obs = data.frames.get("observation").double()
    mean, std = obs.mean(0), obs.std(0)
    std = std.clamp_min(max(float(std.max()) * rel_floor, 1e-12))
    return mean.float(), std.float()


def action_scale(data: EpisodeFrames) -> torch.Tensor:
    """RMS ``[A]`` of the actions over all frames after the first of each episode (floored at 1e-6)."""
    act = data.frames.get("action")
    body = data.frames.get(STEP_KEY) > 0
    a = act[body] if bool(body.any()) else act
    return a.double().pow(2).mean(0).sqrt().clamp_min(1e-6).float()


def check_finite_frames(td: TensorDictBase, what: str = "batch") -> None:
    """Raise :class:`ModelError` naming the sequence (flat batch index) and step of the first non-finite
    ``observation`` or ``action`` in ``td`` (leaves ``[..., T, D]``)."""
    for key in ("observation", "action"):
        v = td.get(key)
        bad = ~torch.isfinite(v).all(-1)  # [..., T]
        if bad.any():
            idx = torch.nonzero(bad)[0].tolist()
            seq = None
            if len(idx) > 1:
                seq = 0
                for size, i in zip(bad.shape[:-1], idx[:-1]):
                    seq = seq * size + i
            raise ModelError(f"non-finite {key} in the {what} ({int(bad.sum())} frame(s) affected)", key=key,
                             episode=seq, step=idx[-1])


def _tuple(k) -> tuple:
    return k if isinstance(k, tuple) else (k,)


def _key(k):
    return tuple(k.split("/")) if isinstance(k, str) and "/" in k else k


def _name(k) -> str:
    return "/".join(k) if isinstance(k, tuple) else str(k)
