"""DMPs as TensorDict policies for the page env: open loop (:class:`DMPPolicy`) and perceptually coupled
closed loop (:class:`CoupledDMPPolicy`, eq. 2.21).

Both write ``"action"``: joint position targets (rad) for the env's next 10 ms step. At env time t_k = k dt the
target is the primitive at t_{k+1} (the env ramps toward it during the step — the lead
:class:`~tactrl.primitives.TrajectoryPolicy` uses too), clipped into the arm's joint limits when the DMP has
them (clipped entries are counted in ``clipped``). Targets are float32, the env's action dtype.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch
from tensordict.nn import TensorDictModule
from torch import nn

from ._coupling import PerceptualCoupling
from ._dmp import DMP, DMPError, DMPStepper


class DMPCommand(nn.Module):
    """``time [*B, 1]`` (s since reset) -> the precomputed target ``[*B, J]`` of the step starting then."""

    def __init__(self, targets: np.ndarray, step_s: float) -> None:
        super().__init__()
        q = np.asarray(targets, dtype=np.float32)
        if q.ndim != 2 or q.shape[0] < 1 or not np.isfinite(q).all():
            raise DMPError(f"targets must be finite [T, J], got shape {list(q.shape)}")
        self.step_s = float(step_s)
        self.register_buffer("targets", torch.from_numpy(q.copy()))

    def forward(self, time_s: torch.Tensor) -> torch.Tensor:
        k = torch.round(time_s.detach().to(torch.float64) / self.step_s).long().clamp(0, self.targets.shape[0] - 1)
        return self.targets[k[..., 0]].to(time_s.device)


class DMPPolicy(TensorDictModule):
    """Open-loop DMP: reads ``("time","sim")``, writes ``"action"``. ``targets`` ``[steps, J]`` (float32 rad) is
    the whole trajectory, for a rollout path that takes all targets at once."""

    def __init__(self, dmp: DMP | None, steps: int, step_s: float, targets: np.ndarray | None = None,
                 clipped: int = 0) -> None:
        if targets is None:
            if dmp is None:
                raise DMPError("DMPPolicy needs a DMP or precomputed targets")
            targets, clipped = dmp.targets(int(steps), float(step_s))
        elif np.asarray(targets).shape[0] != int(steps):
            raise DMPError(f"targets must hold {int(steps)} steps, got {np.asarray(targets).shape[0]}")
        super().__init__(DMPCommand(targets, step_s), in_keys=[("time", "sim")], out_keys=["action"])
        self.dmp = dmp
        self.clipped = int(clipped)

    @classmethod
    def from_targets(cls, targets: np.ndarray, step_s: float, clipped: int = 0) -> "DMPPolicy":
        """A policy playing precomputed targets ``[steps, J]`` (rad; e.g. one row of a batched
        :meth:`DMP.targets`)."""
        targets = np.asarray(targets)
        return cls(None, targets.shape[0], step_s, targets=targets, clipped=clipped)

    @property
    def targets(self) -> np.ndarray:
        return self.module.targets.numpy()


Sense = Callable[[np.ndarray, np.ndarray], np.ndarray]


class CoupledDMPCommand(nn.Module):
    """Closed-loop eq. 2.21: integrates the DMP one control step ahead with the coupling term of the touch felt now.

    Inputs ``time [1]``, ``pdc [2]``, ``electrodes [2, 19]`` (one env, unbatched); ``sense(pdc, electrodes)`` maps
    the touch *relative to the episode's first reading* (counts) to the coupling's C channels (a
    :mod:`tactrl.rewards` representation). A call at time 0 starts a new episode (state and tare reset).
    """

    def __init__(self, dmp: DMP, coupling: PerceptualCoupling, sense: Sense, step_s: float) -> None:
        super().__init__()
        if coupling.weights.shape[0] != dmp.n_joints:
            raise DMPError(f"coupling weights are for {coupling.weights.shape[0]} joints, the DMP has {dmp.n_joints}")
        self.dmp, self.coupling, self.sense, self.step_s = dmp, coupling, sense, float(step_s)
        self._stepper: DMPStepper | None = None
        self._tare: tuple[np.ndarray, np.ndarray] | None = None
        self.clipped = 0
        self.channels: list[np.ndarray] = []  # S_cur per call, for inspection

    def forward(self, time_s: torch.Tensor, pdc: torch.Tensor, electrodes: torch.Tensor) -> torch.Tensor:
        if time_s.numel() != 1:
            raise DMPError(f"CoupledDMPPolicy drives one env (unbatched); got time of shape {list(time_s.shape)}")
        t = float(time_s.reshape(-1)[0])
        p = pdc.detach().cpu().numpy().astype(np.float64)
        e = electrodes.detach().cpu().numpy().astype(np.float64)
        if self._stepper is None or t < 0.5 * self.step_s:
            self._stepper = DMPStepper(self.dmp)
            self._tare = (p.copy(), e.copy())
            self.clipped = 0
            self.channels = []
        current = np.asarray(self.sense(p - self._tare[0], e - self._tare[1]), dtype=np.float64)
        self.channels.append(current)
        extra = self.coupling.term(float(self.dmp.phase(t)), current)
        dt = t + self.step_s - self._stepper.t
        if dt > 1e-12:
            self._stepper.advance(dt, extra)
        q, n = self.dmp.clip(self._stepper.y.copy())
        self.clipped += n
        return torch.as_tensor(q, dtype=torch.float32).reshape(time_s.shape[:-1] + (q.shape[-1],))


class CoupledDMPPolicy(TensorDictModule):
    """Perceptually coupled DMP (eq. 2.21) as a TensorDictModule: reads ``("time","sim")``,
    ``("tactile","pdc")``, ``("tactile","electrodes")``; writes ``"action"``."""

    def __init__(self, dmp: DMP, coupling: PerceptualCoupling, sense: Sense, step_s: float) -> None:
        super().__init__(CoupledDMPCommand(dmp, coupling, sense, step_s),
                         in_keys=[("time", "sim"), ("tactile", "pdc"), ("tactile", "electrodes")], out_keys=["action"])

    @property
    def clipped(self) -> int:
        return self.module.clipped
