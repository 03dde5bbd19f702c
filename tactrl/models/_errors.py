"""``ModelError``: the root exception of tactrl.models; it names the key, episode and step concerned."""

from __future__ import annotations


class ModelError(ValueError):
    """Data or a checkpoint that a world model or latent GP cannot use as asked.

    Attributes:
        key: the config key or TensorDict key concerned (``None`` where it does not apply).
        episode: trajectory id (``("collector","traj_ids")``) or batch index of the sequence concerned.
        step: step (frame) index inside that episode or sequence.
    """

    def __init__(self, message: str, *, key: str | None = None, episode: int | None = None,
                 step: int | None = None) -> None:
        self.key = key
        self.episode = episode
        self.step = step
        self.detail = message
        where = []
        if key is not None:
            where.append(str(key))
        if episode is not None:
            where.append(f"episode {episode}")
        if step is not None:
            where.append(f"step {step}")
        super().__init__(f"{', '.join(where)}: {message}" if where else message)

    def __reduce__(self):  # keep the context through pickling (joblib workers)
        return (_rebuild, (type(self), self.detail, self.key, self.episode, self.step))


def _rebuild(cls, message, key, episode, step):
    return cls(message, key=key, episode=episode, step=step)


class CheckpointMismatchError(ModelError):
    """A resume or load from a checkpoint written for another model kind or config."""
