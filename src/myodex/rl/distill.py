"""The student baseline (paper appendix "Imitation learning"): observation-action pairs from each
expert on its own task(s), stored on disk, then behaviour cloning into one policy of the same size
(Adadelta, learning rate 0.25, batch 256, 10 epochs).

States come from the expert's *stochastic* rollouts (the simulation is deterministic, so mean-action
rollouts would repeat one episode); the label is the expert's mean action in that state. The student
is saved as an ordinary checkpoint (iteration 0) that ``eval`` and ``finetune`` accept; its value
function is untrained and its log-std is the PPO default, so fine-tuning starts exploring as a fresh
run does.

Run directory: ``config.json``, ``dataset/expert_<k>.npz`` (``observations``, ``actions``, ``task``),
``checkpoints/iter_0.zip`` + ``latest.json``, ``metrics.csv`` (the student on the experts' tasks).
A rerun reuses finished dataset files and skips a finished student.
"""

from __future__ import annotations

import dataclasses
import io
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from myodex import __version__
from myodex.env.rollout import rollout
from myodex.env.tracking import TrackingBatch
from myodex.env.vec_env import assign_tasks
from myodex.rl.checkpoint import ObservationStats, save_checkpoint
from myodex.rl.policy import TrainedPolicy
from myodex.system import write_atomic
from myodex.rl.config import DistillConfig, TrainConfig
from myodex.rl.evaluation import EVAL_SEED_OFFSET, evaluate
from myodex.rl.run_dir import RunDirectory, resolve_checkpoint
from myodex.rl.algorithms import build_model
from myodex.rl.training import make_training_env
from myodex.tasks import resolve_tasks


@dataclass
class DistillResult:
    checkpoint: Path
    samples: int
    final_loss: float
    final_metrics: list[dict[str, Any]]


def collect(policy: TrainedPolicy, samples: int, num_envs: int, seed: int, progress=None) -> dict[str, np.ndarray]:
    """``samples`` (observation, mean action) pairs from stochastic rollouts on the expert's tasks, in the
    evaluation protocol the student is measured in (``EnvConfig.for_evaluation``)."""
    tasks = resolve_tasks(policy.train_config.tasks)
    env_tasks = assign_tasks(tasks, max(num_envs, len(tasks)))
    batch = TrackingBatch(env_tasks, policy.train_config.env.for_evaluation(), seed=seed)
    rng = np.random.default_rng([seed, 2])
    steps = -(-samples // batch.num_envs)
    observations = np.empty((steps * batch.num_envs, batch.layout.size), dtype=np.float32)
    actions = np.empty((steps * batch.num_envs, policy.model.action_space.shape[0]), dtype=np.float32)
    task_ids = np.tile(batch.task_index, steps)
    labels: list[np.ndarray] = []

    def step(observation: np.ndarray):
        mean, std = policy.distribution(observation)
        labels.append(policy.squash(mean))  # the expert's deterministic action (any algorithm); the student is PPO
        return batch.step(policy.squash(mean + std * rng.standard_normal(mean.shape)))

    for k, done in enumerate(rollout(batch, step, steps=steps)):
        rows = slice(k * batch.num_envs, (k + 1) * batch.num_envs)
        observations[rows], actions[rows] = done.observation, labels.pop()
        if progress is not None:
            progress.update(batch.num_envs)
    names = np.array([t.name for t in batch.unique_tasks])
    return {"observations": observations[:samples], "actions": actions[:samples], "task": names[task_ids[:samples]]}


def behaviour_clone(model, stats: ObservationStats, observations: np.ndarray, actions: np.ndarray,
                    config: DistillConfig, progress=None) -> list[float]:
    """Fit the policy's mean action to the labels (MSE), Adadelta; returns the mean loss per epoch."""
    policy = model.policy
    parameters = list(policy.mlp_extractor.policy_net.parameters()) + list(policy.action_net.parameters())
    optimizer = torch.optim.Adadelta(parameters, lr=config.learning_rate)
    inputs = torch.as_tensor(stats.normalize(observations))
    targets = torch.as_tensor(actions)
    generator = torch.Generator().manual_seed(config.seed)
    losses = []
    for _ in range(config.epochs):
        order = torch.randperm(len(inputs), generator=generator)
        total = 0.0
        for start in range(0, len(order), config.batch_size):
            index = order[start:start + config.batch_size]
            mean = policy.get_distribution(inputs[index]).distribution.mean
            loss = torch.nn.functional.mse_loss(mean, targets[index])
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            total += loss.item() * len(index)
        losses.append(total / len(order))
        if progress is not None:
            progress.set_postfix(loss=f"{losses[-1]:.5f}")
            progress.update(1)
    return losses


def distill(config: DistillConfig, run_dir: str | Path, progress: bool = True) -> DistillResult:
    run = RunDirectory(run_dir)
    expert_paths = [resolve_checkpoint(e) for e in config.experts]
    experts = [TrainedPolicy.load(p) for p in expert_paths]
    layouts = {_env_key(e.train_config.env) for e in experts}
    if len(layouts) > 1:
        raise ValueError("experts were trained with different environment configurations; a student needs one observation layout")
    task_names = list(dict.fromkeys(name for e in experts for name in e.header["config"]["task_names"]))
    reference = experts[0].train_config
    student_config = TrainConfig(tasks=",".join(task_names), iterations=1, num_envs=_num_envs(len(task_names), reference),
                                 seed=config.seed, env=dataclasses.replace(reference.env, num_threads=None), ppo=reference.ppo)
    run.prepare({"distill": dataclasses.asdict(config), "expert_checkpoints": [str(p) for p in expert_paths],
                 "student": student_config.to_dict(), "myodex_version": __version__})
    latest = run.latest_checkpoint()
    if latest is not None:
        student = TrainedPolicy.load(latest)
        return DistillResult(latest, len(experts) * config.samples_per_expert, float(student.header["bc_loss"][-1]),
                             [r for r in run.read_metrics()])
    started = time.perf_counter()
    bar = _bar(progress, len(experts) * config.samples_per_expert, "collect", "samples")
    dataset_dir = run.path / "dataset"
    dataset_dir.mkdir(exist_ok=True)
    parts = []
    for k, expert in enumerate(experts):
        path = dataset_dir / f"expert_{k}.npz"
        if path.exists():
            part = dict(np.load(path))
            if bar is not None:
                bar.update(len(part["observations"]))
        else:
            part = collect(expert, config.samples_per_expert, config.num_envs, config.seed + 1000 * k, bar)
            buffer = io.BytesIO()
            np.savez(buffer, **part)
            write_atomic(path, buffer.getvalue())
        parts.append(part)
    if bar is not None:
        bar.close()
    observations = np.concatenate([p["observations"] for p in parts])
    actions = np.concatenate([p["actions"] for p in parts])
    env = make_training_env(student_config)
    model = build_model(env, student_config)
    stats = ObservationStats(observations.mean(axis=0), observations.var(axis=0), float(len(observations)),
                             reference.ppo.clip_observations, reference.ppo.normalize_observations)
    bar = _bar(progress, config.epochs, "behaviour cloning", "epoch")
    losses = behaviour_clone(model, stats, observations, actions, config, bar)
    if bar is not None:
        bar.close()
    header = {"iteration": 0, "samples": 0, "wall_time_s": round(time.perf_counter() - started, 2),
              "config": student_config.to_dict(), "distilled_from": [str(p) for p in expert_paths],
              "bc_loss": losses, "dataset_samples": int(len(observations))}
    save_checkpoint(run.checkpoint_path(0), model, stats, header)
    run.mark_latest(0, keep=1, milestones=())
    student = TrainedPolicy.load(run.checkpoint_path(0))
    rows = evaluate(student, resolve_tasks(student_config.tasks), episodes=config.eval_episodes, seed=config.seed + EVAL_SEED_OFFSET)
    for row in rows:
        row.update(iteration=0, samples=0, wall_time_s=round(time.perf_counter() - started, 2))
    run.truncate_metrics(-1)
    run.append_metrics(rows)
    env.close()
    return DistillResult(run.checkpoint_path(0), len(observations), losses[-1], rows)


def _env_key(config) -> str:
    """The env configuration minus the machine-specific thread count, as a comparable string."""
    return json.dumps(dataclasses.asdict(dataclasses.replace(config, num_threads=None)), sort_keys=True)


def _num_envs(num_tasks: int, reference: TrainConfig) -> int:
    """The smallest divisor of the iteration size that gives every task an environment."""
    spi = reference.ppo.samples_per_iteration
    return next(n for n in range(max(num_tasks, reference.num_envs), spi + 1) if spi % n == 0)


def _bar(enabled: bool, total: int, desc: str, unit: str):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit=unit, file=sys.stderr, dynamic_ncols=True)
