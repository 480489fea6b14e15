"""``TrainedPolicy``: the one inference interface to a checkpoint, used by evaluation, rendering,
synergy analysis, distillation and fine-tuning. Observations are normalised with the statistics
training used (``ObservationStats.normalize``, tested equal to SB3's ``VecNormalize``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch

from myodex.rl.algorithms import action_distribution, squash
from myodex.rl.checkpoint import ObservationStats, read_checkpoint
from myodex.rl.config import TrainConfig
from myodex.rl.run_dir import resolve_checkpoint


class TrainedPolicy:
    """A checkpoint ready to act: normalises observations and samples or takes the mean action.

    Stochastic actions are drawn with this object's own numpy generator, so evaluation is
    reproducible and never disturbs the training process's global torch random state.
    """

    def __init__(self, model, stats: ObservationStats, header: dict[str, Any], path: Path | None = None):
        self.model, self.stats, self.header, self.path = model, stats, header, path

    @classmethod
    def load(cls, path: str | Path) -> "TrainedPolicy":
        path = resolve_checkpoint(path)
        return cls(*read_checkpoint(path), path=path)

    @property
    def train_config(self):
        return TrainConfig.from_dict(self.header["config"])

    @property
    def iteration(self) -> int:
        return int(self.header["iteration"])

    @property
    def label(self) -> str:
        """``RUN@ITERATION`` for a checkpoint inside a run directory, else ``FILE@ITERATION`` (a shipped policy)."""
        inside_run = self.path is not None and self.path.parent.name == "checkpoints"
        name = self.path.parent.parent.name if inside_run else (self.path.stem if self.path else "policy")
        return f"{name}@{self.iteration}"

    def distribution(self, observation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Mean and standard deviation of the (unsquashed) Gaussian policy for a batch."""
        width = self.stats.mean.shape[-1]
        if np.shape(observation)[-1] != width:
            raise ValueError(f"{self.path}: the policy observes {width} floats, this observation has "
                             f"{np.shape(observation)[-1]}: make the env with the policy's settings "
                             "(policy.train_config.env; e.g. observe_activations, target_lookahead, robot)")
        return action_distribution(self.algorithm, self.model, torch.as_tensor(self.stats.normalize(observation)))

    @property
    def algorithm(self) -> str:
        """The algorithm that trained it (checkpoints before off-policy learners: PPO)."""
        return self.header.get("config", {}).get("algorithm", "ppo")

    @property
    def squash(self) -> Callable[[np.ndarray], np.ndarray]:
        """Maps the Gaussian's samples into the action box: clip (PPO) or tanh (SAC, TQC, CrossQ)."""
        return squash(self.algorithm)

    def act(self, observation: np.ndarray, deterministic: bool | np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Actions for a batch; ``deterministic`` may be one flag or one per row."""
        mean, std = self.distribution(observation)
        sample = mean + std * rng.standard_normal(mean.shape).astype(np.float32)
        mask = np.broadcast_to(np.asarray(deterministic, dtype=bool), mean.shape[:1])
        return self.squash(np.where(mask[:, None], mean, sample))
