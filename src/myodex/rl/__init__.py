"""Reinforcement learning: PPO training, checkpoints, evaluation.

Names are imported on first use, so light tools (the CLI's error handling, ``myodex tasks``) do
not pay for importing torch and stable-baselines3.
"""

import importlib

_EXPORTS = {
    "CheckpointError": "myodex.rl.checkpoint",
    "TrainedPolicy": "myodex.rl.policy",
    "PPOConfig": "myodex.rl.config",
    "TrainConfig": "myodex.rl.config",
    "evaluate": "myodex.rl.evaluation",
    "ConfigMismatchError": "myodex.rl.run_dir",
    "RunDirectory": "myodex.rl.run_dir",
    "TrainResult": "myodex.rl.training",
    "train": "myodex.rl.training",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module 'myodex.rl' has no attribute {name!r}")
    return getattr(importlib.import_module(_EXPORTS[name]), name)
