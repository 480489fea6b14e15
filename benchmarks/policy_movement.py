"""How far did a policy move between two checkpoints of one run, per task? A check of multi-task interference.

SB3 logs each PPO update's approximate KL within the update (``train/approx_kl``); that says how far one update
moves the policy, not how much of it stays. This benchmark compares two saved checkpoints (e.g. 10 iterations
apart) on the states the later policy visits: each task's episodes from the paper's start (t = 0 at the pre-grasp)
with the later policy's sampled actions, and on those states the exact KL(earlier || later) of the two diagonal
Gaussians, summed over the shoulder's 6 action dimensions and over the rest (the muscles, or the Adroit's hand
servos), with the mean |change of the action mean| and each policy's std. Large within-update KL (the log) with a
net movement no larger than a single-task run's (here) is the mark of updates that are mostly undone.

    python benchmarks/policy_movement.py EARLIER.zip LATER.zip [--tasks myodex14] [--episodes 2] [--out FILE]
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from myodex.bench import write_record
from myodex.env import TrackingBatch
from myodex.env.observation import NUM_ARM
from myodex.env.rollout import rollout
from myodex.rl import TrainedPolicy
from myodex.tasks import resolve_tasks


def gaussian_kl(mean_p: np.ndarray, std_p: np.ndarray, mean_q: np.ndarray, std_q: np.ndarray) -> np.ndarray:
    """Per-dimension KL(p || q) of diagonal Gaussians, elementwise."""
    return np.log(std_q / std_p) + (std_p**2 + (mean_p - mean_q) ** 2) / (2 * std_q**2) - 0.5


def visited_observations(policy: TrainedPolicy, tasks, episodes: int, seed: int) -> dict[str, np.ndarray]:
    """Each task's observations over ``episodes`` first episodes of ``policy``'s sampled actions (evaluation starts)."""
    env = dataclasses.replace(policy.train_config.env, num_threads=1).for_evaluation()
    batch = TrackingBatch([task for task in tasks for _ in range(episodes)], env, seed=seed)
    rng = np.random.default_rng(seed)
    seen: list[list[np.ndarray]] = [[] for _ in range(batch.num_envs)]

    def step(observation: np.ndarray):
        mean, std = policy.distribution(observation)
        return batch.step(policy.squash(mean + std * rng.standard_normal(mean.shape).astype(np.float32)))

    for done in rollout(batch, step):
        for i in np.flatnonzero(done.first_episode):  # the batch runs in lock-step: later episodes are left out
            seen[i].append(done.observation[i])
    return {task.name: np.concatenate([np.array(seen[k * episodes + e]) for e in range(episodes)])
            for k, task in enumerate(tasks)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("earlier", help="checkpoint (or run directory: its latest)")
    parser.add_argument("later", help="a later checkpoint of the same run")
    parser.add_argument("--tasks", default=None, help="default: the later checkpoint's training tasks")
    parser.add_argument("--episodes", type=int, default=2, help="sampled episodes per task")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default=None, help="write the JSON record here (default: nowhere)")
    args = parser.parse_args()
    if args.episodes < 1:
        parser.error("--episodes must be >= 1")
    earlier, later = TrainedPolicy.load(args.earlier), TrainedPolicy.load(args.later)
    if earlier.stats.mean.shape != later.stats.mean.shape:
        parser.error(f"{earlier.label} and {later.label} observe different layouts: compare checkpoints of one run")
    tasks = resolve_tasks(args.tasks or later.train_config.tasks)
    observations = visited_observations(later, tasks, args.episodes, args.seed)
    print(f"{earlier.label} -> {later.label}, {args.episodes} sampled episode(s) per task from the pre-grasp")
    print(f"{'task':20s} | {'KL arm':>7s} | {'KL rest':>7s} | {'|d mean| arm':>12s} | {'|d mean| rest':>13s} | std arm / rest, earlier -> later")
    rows = []
    for task in tasks:
        o = observations[task.name]
        (mean_e, std_e), (mean_l, std_l) = earlier.distribution(o), later.distribution(o)
        kl = gaussian_kl(mean_e, std_e, mean_l, std_l)
        shift = np.abs(mean_e - mean_l)
        row = {"task": task.name, "states": len(o),
               "kl_arm": float(kl[:, :NUM_ARM].sum(1).mean()), "kl_rest": float(kl[:, NUM_ARM:].sum(1).mean()),
               "mean_shift_arm": float(shift[:, :NUM_ARM].mean()), "mean_shift_rest": float(shift[:, NUM_ARM:].mean()),
               "std_arm": [float(std_e[:, :NUM_ARM].mean()), float(std_l[:, :NUM_ARM].mean())],
               "std_rest": [float(std_e[:, NUM_ARM:].mean()), float(std_l[:, NUM_ARM:].mean())]}
        rows.append(row)
        print(f"{task.name:20s} | {row['kl_arm']:7.3f} | {row['kl_rest']:7.3f} | {row['mean_shift_arm']:12.4f} | "
              f"{row['mean_shift_rest']:13.4f} | {row['std_arm'][0]:.3f} / {row['std_rest'][0]:.3f} -> "
              f"{row['std_arm'][1]:.3f} / {row['std_rest'][1]:.3f}", flush=True)
    if len(rows) > 1:
        print(f"{'mean':20s} | {np.mean([r['kl_arm'] for r in rows]):7.3f} | {np.mean([r['kl_rest'] for r in rows]):7.3f}")
    write_record(args.out, {"earlier": earlier.label, "later": later.label, "episodes": args.episodes, "rows": rows})


if __name__ == "__main__":
    main()
