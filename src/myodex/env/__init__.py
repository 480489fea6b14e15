"""The MyoDM environment: physics backend, observation, reward, metrics, batched and single envs."""

from myodex.env.config import EnvConfig, RewardConfig
from myodex.env.gym_env import MyoDexEnv
from myodex.env.tracking import ACTION_SIZE, TrackingBatch
from myodex.env.vec_env import MyoDexVecEnv

__all__ = ["ACTION_SIZE", "EnvConfig", "MyoDexEnv", "MyoDexVecEnv", "RewardConfig", "TrackingBatch"]
