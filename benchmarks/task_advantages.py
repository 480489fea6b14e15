"""How much does each task weigh in a multi-task PPO update? Advantage scale per task in a checkpoint's rollouts.

SB3 standardises advantages over each minibatch of all tasks together, so a task whose advantages are large (its
returns vary and its critic predicts them badly) pulls the policy far more than a task on which the critic is close.
This benchmark loads a checkpoint into its own training setup (its tasks, envs, start distribution and grasp
curriculum; the observation normaliser frozen), collects ``--rollouts`` PPO rollouts with the policy unchanged, and
prints per task: the advantages' std and mean (GAE, the run's gamma and lambda, before any standardisation), the
task's share of the summed |advantage|, the mean return target and the critic's RMS error against it. The run's
``--ppo advantage_normalization=task`` makes every task's std 1 instead.

    python benchmarks/task_advantages.py CHECKPOINT.zip [--rollouts 2] [--out FILE]
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np
import torch

from myodex.bench import write_record
from myodex.rl.checkpoint import read_checkpoint
from myodex.rl.config import TrainConfig
from myodex.rl.training import make_training_env, restore_training_state


def rollout_advantages(path: str, rollouts: int) -> tuple[list[str], np.ndarray, np.ndarray, np.ndarray]:
    """The env columns' task names and the (steps x envs) advantages, returns and values of ``rollouts`` rollouts."""
    from stable_baselines3.common.callbacks import BaseCallback

    _, _, header = read_checkpoint(path)  # its config first: the env the model is then loaded onto
    config = TrainConfig.from_dict(header["config"])
    config = dataclasses.replace(config, env=dataclasses.replace(config.env, num_threads=1))
    env = make_training_env(config)
    model, stats, header = read_checkpoint(path, env=env)
    restore_training_state(env, stats, header, path)
    env.training = False  # the normaliser as the checkpoint left it
    grabbed: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []

    class Grab(BaseCallback):
        def _on_step(self) -> bool:
            return True

        def _on_rollout_end(self) -> None:  # after SB3's GAE, before its update
            buffer = self.model.rollout_buffer
            grabbed.append((buffer.advantages.copy(), buffer.returns.copy(), buffer.values.copy()))

    model.learning_rate, model.n_epochs = 0.0, 1  # the updates leave the policy as it is
    model._setup_lr_schedule()
    model.learn(total_timesteps=rollouts * config.samples_per_iteration, callback=Grab(), reset_num_timesteps=False)
    advantages, returns, values = (np.concatenate([g[i] for g in grabbed]) for i in range(3))
    return [task.name for task in env.venv.env_tasks], advantages, returns, values


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("checkpoint", help="a PPO checkpoint of a (multi-task) run")
    parser.add_argument("--rollouts", type=int, default=2, help="rollouts of the run's samples_per_iteration")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default=None, help="write the JSON record here (default: nowhere)")
    args = parser.parse_args()
    if args.rollouts < 1:
        parser.error("--rollouts must be >= 1")
    torch.manual_seed(args.seed)
    names, advantages, returns, values = rollout_advantages(args.checkpoint, args.rollouts)
    columns = np.asarray(names)
    total = float(np.abs(advantages).sum())
    print(f"{args.checkpoint}: {advantages.size} samples over {args.rollouts} rollout(s)")
    print(f"{'task':20s} | {'adv std':>7s} | {'adv mean':>8s} | {'|adv| share':>11s} | {'return':>7s} | {'critic RMSE':>11s}")
    rows = []
    for name in dict.fromkeys(names):
        a, r, v = (x[:, columns == name] for x in (advantages, returns, values))
        row = {"task": name, "advantage_std": float(a.std()), "advantage_mean": float(a.mean()),
               "share": float(np.abs(a).sum() / total), "return_mean": float(r.mean()),
               "critic_rmse": float(np.sqrt(((r - v) ** 2).mean()))}
        rows.append(row)
        print(f"{name:20s} | {row['advantage_std']:7.2f} | {row['advantage_mean']:8.2f} | {row['share']:11.3f} | "
              f"{row['return_mean']:7.1f} | {row['critic_rmse']:11.2f}", flush=True)
    stds = [row["advantage_std"] for row in rows]
    print(f"all tasks: advantage std {advantages.std():.2f}; per task {min(stds):.2f}-{max(stds):.2f} "
          f"(ratio {max(stds) / min(stds):.1f})")
    write_record(args.out, {"checkpoint": args.checkpoint, "rollouts": args.rollouts, "rows": rows})


if __name__ == "__main__":
    main()
