"""The learners behind one interface: which stable-baselines3 class a run uses, how it is built from
a ``TrainConfig``, and how its policy's action distribution is read.

PPO's policy is a Gaussian whose samples are clipped to the action box; SAC, TQC and CrossQ squash a
Gaussian with tanh. ``action_distribution`` returns the Gaussian before either, ``squash`` maps it
into the box, so evaluation, rendering, distillation and the expected-control mode treat every
algorithm the same way.
"""

from __future__ import annotations

from typing import Callable, Sequence

import numpy as np
import torch

from myodex.env.observation import NUM_ARM
from myodex.rl.config import PPOConfig, TrainConfig

_ACTIVATION = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU, "elu": torch.nn.ELU}


def algorithm_class(name: str) -> type:
    """The stable-baselines3 / sb3-contrib class of algorithm ``name``."""
    if name == "ppo":
        from stable_baselines3 import PPO

        return PPO
    if name == "sac":
        from stable_baselines3 import SAC

        return SAC
    from sb3_contrib import TQC, CrossQ

    return {"tqc": TQC, "crossq": CrossQ}[name]


def is_off_policy(name: str) -> bool:
    return name != "ppo"


def build_model(env, config: TrainConfig):
    """A new model for ``config.algorithm``. SB3 initialises the action-mean bias at 0 and action 0 is
    the pre-grasp shoulder target (held by the default ``arm_dynamics="compensated"``), so the initial
    mean action holds the arm at the pre-grasp (TCDM's ``warm_start_mean``). The squashed (off-policy) actors'
    mean layer starts at PyTorch's default init (on the default recipe's duck-lift mean |action| 0.04, up to 0.17,
    where PPO's orthogonal gain 0.01 gives a few hundredths), so it is zeroed: their first mean action is action 0
    exactly, tanh(0) = 0. The muscles at action 0 are at excitation 0.076 under the paper's sigmoid
    map, which folds the hand within 0.2 s; ``muscle_action="hold"`` makes action 0 the activations
    that hold the pre-grasp."""
    cls = algorithm_class(config.algorithm)
    if not is_off_policy(config.algorithm):
        ppo = config.ppo
        model = cls(
            "MlpPolicy", env,
            learning_rate=ppo.learning_rate, n_steps=config.n_steps, batch_size=ppo.batch_size,
            n_epochs=ppo.n_epochs, gamma=ppo.gamma, gae_lambda=ppo.gae_lambda, clip_range=ppo.clip_range,
            ent_coef=ppo.ent_coef, vf_coef=ppo.vf_coef, max_grad_norm=ppo.max_grad_norm, target_kl=ppo.target_kl,
            use_sde=ppo.use_sde, sde_sample_freq=ppo.sde_sample_freq,
            policy_kwargs={
                "net_arch": {"pi": list(ppo.policy_layers), "vf": list(ppo.value_layers)},
                "activation_fn": _ACTIVATION[ppo.activation],
                "log_std_init": ppo.log_std_init,
            },
            seed=config.seed, device="cpu", verbose=0,
        )
        reset_log_std(model, ppo)
    else:
        off = config.off_policy
        options = {"policy_delay": off.policy_delay} if config.algorithm == "crossq" else {"tau": off.tau}
        model = cls(
            "MlpPolicy", env,
            learning_rate=off.learning_rate, buffer_size=off.buffer_size, learning_starts=off.learning_starts,
            batch_size=off.batch_size, gamma=off.gamma, train_freq=off.train_freq, gradient_steps=off.gradient_steps,
            ent_coef=off.ent_coef if off.ent_coef.startswith("auto") else float(off.ent_coef),
            policy_kwargs={"net_arch": {"pi": list(off.policy_layers), "qf": list(off.critic_layers)}},
            seed=config.seed, device="cpu", verbose=0, **options,
        )
    if config.env.action_plan or is_off_policy(config.algorithm):
        zero_action_mean(model)
    return model


def zero_action_mean(model) -> None:
    """Zero the layer that outputs the action mean, so the mean is exactly 0 at every input, the env's action 0.
    With ``EnvConfig.action_plan`` action 0 plays the plan (residual policy learning's start), and an open-loop plan
    is fragile: SB3's small initial output (orthogonal init, gain 0.01: a few hundredths) cut the Adroit duck plan's
    S from 0.761 to 0.373. A fine-tuning with ``TrainConfig.reset_action_mean`` starts there on a prior's features.
    The gradients of the zeroed weights are not zero, so the mean still learns."""
    layer = model.policy.action_net if hasattr(model.policy, "action_net") else model.actor.mu
    with torch.no_grad():
        layer.weight.zero_()
        layer.bias.zero_()


def reset_log_std(model, ppo: PPOConfig) -> None:
    """Set a PPO policy's exploration to its initial value: ``ppo.log_std_init`` on every action, or
    ``ppo.arm_log_std_init`` on the shoulder actions where given (per action; with gSDE per feature
    and action)."""
    with torch.no_grad():
        model.policy.log_std.fill_(ppo.log_std_init)
        if ppo.arm_log_std_init is not None:
            model.policy.log_std[..., :NUM_ARM] = ppo.arm_log_std_init


def standardise_advantages_by_task(advantages: np.ndarray, env_tasks: Sequence[str]) -> None:
    """Standardise a PPO rollout's advantages (steps x envs, in place) over each task's envs to mean 0 and std 1
    (``PPOConfig.advantage_normalization="task"``): a task whose returns the critic predicts badly no longer outweighs
    the others in the update. A task whose advantages are all equal keeps them centred, unscaled."""
    names = np.asarray(env_tasks)
    for name in dict.fromkeys(env_tasks):
        columns = advantages[:, names == name]
        centred = columns - columns.mean()
        std = centred.std()
        advantages[:, names == name] = centred / std if std > 1e-8 else centred


def action_distribution(name: str, model, observation: torch.Tensor) -> tuple[np.ndarray, np.ndarray]:
    """Mean and standard deviation of algorithm ``name``'s policy Gaussian before clipping or squashing."""
    with torch.no_grad():
        if is_off_policy(name):
            model.policy.set_training_mode(False)
            mean, log_std, _ = model.policy.actor.get_action_dist_params(observation)
            return mean.numpy(), torch.exp(log_std).numpy()
        distribution = model.policy.get_distribution(observation).distribution
        return distribution.mean.numpy(), distribution.stddev.numpy()


def squash(name: str) -> Callable[[np.ndarray], np.ndarray]:
    """How algorithm ``name`` maps its Gaussian's samples into the action box [-1, 1]."""
    if is_off_policy(name):
        return np.tanh
    return lambda actions: np.clip(actions, -1.0, 1.0)
