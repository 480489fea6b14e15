"""How often does exploration around action 0 lift the object? A screen of start/action levers
before any learning: each variant runs episodes of pure Gaussian action noise (std 0.2, TCDM's
initial policy std) around action 0 and counts the episodes whose object got at least 2 cm up.

A policy can only learn to lift from lifts it has seen; on the plateau ("hold the object still")
none of its noisy episodes lift. Variants: the shoulder's action 0 (``arm_action``: hold the
pre-grasp, or follow the reference object), the object weight of the lift curriculum, and the
noise (white: redrawn every 20 ms step; held: redrawn every 8 steps, like gSDE's sde_sample_freq=8).
All on the `start` recipe's environment (muscles holding the repaired pre-grasp, a quarter of the
shoulder range). Prints a table; writes JSON only where ``--out`` says.

    python benchmarks/exploration_lift.py [--tasks duck-lift,mug-drink3,stamp-stamp1,cup-drink1] [--episodes 32]
"""

from __future__ import annotations

import argparse
import itertools

import numpy as np

from myodex.bench import write_record
from myodex.env import TrackingBatch
from myodex.env.rollout import rollout
from myodex.overrides import apply_overrides
from myodex.rl.recipes import get_recipe
from myodex.tasks import resolve_tasks

LIFTED = 0.02  # m above the start height
STD = 0.2
HOLD_STEPS = 8


def run_variant(task, arm_action: str, weight: float, noise: str, episodes: int, seed: int) -> dict:
    config = apply_overrides(get_recipe("start").env_config(), [f"arm_action={arm_action}", f"object_weight={weight}"])
    batch = TrackingBatch([task] * episodes, config, seed=seed)
    rng = np.random.default_rng(seed)
    draw = rng.normal(0.0, STD, (episodes, batch.action_size))
    metrics: list[dict] = [{}] * episodes
    counter = itertools.count()

    def step(_observation):
        nonlocal draw
        if noise == "white" or next(counter) % HOLD_STEPS == 0:
            draw = rng.normal(0.0, STD, draw.shape)
        return batch.step(np.clip(draw, -1.0, 1.0))

    for done in rollout(batch, step):
        for i in done.ended[done.first_episode[done.ended]]:
            metrics[i] = batch.episode_metrics(i)
    lifts = np.array([m["max_lift"] for m in metrics])
    return {"task": task.name, "arm_action": arm_action, "object_weight": weight, "noise": noise,
            "episodes": episodes, "lifted_fraction": float(np.mean(lifts >= LIFTED)),
            "mean_max_lift_cm": float(100 * lifts.mean()), "max_lift_cm": float(100 * lifts.max()),
            "mean_success": float(np.mean([m["success"] for m in metrics])),
            "mean_steps_off_table": float(np.mean([m["steps_off_table"] for m in metrics]))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", default="duck-lift,mug-drink3,stamp-stamp1,cup-drink1")
    parser.add_argument("--episodes", type=int, default=32)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default=None, help="write the JSON record here (default: nowhere)")
    args = parser.parse_args()
    rows = []
    print(f"{'task':14s} {'arm':9s} {'weight':>6s} {'noise':6s} {'lifted':>7s} {'mean lift':>10s} {'max lift':>9s} {'S':>6s} {'off table':>9s}")
    for task in resolve_tasks(args.tasks):
        for arm_action, weight, noise in itertools.product(("pregrasp", "object"), (1.0, 0.2), ("white", "held")):
            row = run_variant(task, arm_action, weight, noise, args.episodes, args.seed)
            rows.append(row)
            print(f"{task.name:14s} {arm_action:9s} {weight:6.1f} {noise:6s} {row['lifted_fraction']:7.2f} "
                  f"{row['mean_max_lift_cm']:8.1f}cm {row['max_lift_cm']:7.1f}cm {row['mean_success']:6.3f} "
                  f"{row['mean_steps_off_table']:9.1f}", flush=True)
    write_record(args.out, {"episodes": args.episodes, "std": STD, "hold_steps": HOLD_STEPS, "rows": rows})


if __name__ == "__main__":
    main()
