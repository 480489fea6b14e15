"""How much does a reference-state start kick the object? Hand-object penetration at the start and the object's
displacement from where it starts after 1 and 10 steps at action 0, for the demonstrated hand clipped into the
joint ranges (``reference_posture=clipped``, what reference-state initialisation used) and repaired out of the
object and the table (``repaired``), on the reference's resting and lifted frames separately.

Every env starts at a random reference step (at least 10 before the end) (``reference_init=1``) under a recipe's environment (default
``shaped``, the recipe with reference-state starts). On lifted frames the object also falls out of a hand that
does not hold it yet; the one-step displacement is the kick. Prints a table; writes JSON only where ``--out`` says.

    python benchmarks/reference_states.py [--tasks duck-lift,mug-drink3,mouse-lift,cup-drink1,stamp-stamp1,airplane-fly1]
        [--recipe shaped] [--starts 48]
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from myodex import physics as scene
from myodex.bench import write_record
from myodex.env import ACTION_SIZE, TrackingBatch
from myodex.env.retarget import max_penetration
from myodex.rl.recipes import get_recipe
from myodex.tasks import resolve_tasks

POSTURES = ("clipped", "repaired")


def measure(task, recipe: str, posture: str, starts: int, seed: int) -> list[dict]:
    """One row per start: its step, whether the reference is lifted there, penetration, displacements."""
    config = dataclasses.replace(get_recipe(recipe).env_config(), reference_init=1.0, reference_posture=posture)
    batch = TrackingBatch([task] * starts, config, seed=seed)
    model = scene.load_model(task.object, config.physics)
    while (late := np.flatnonzero(batch.step_count > task.horizon - 10)).size:  # 10 steps must fit in the episode
        batch.reset(late)
    steps = batch.step_count.copy()
    lifted = batch.target_pose(steps)[0][:, 2] >= batch._lift_threshold
    depth = [max_penetration(model, q) for q in batch.backend.qpos]
    start = batch.geometry()[0].copy()
    moved = []
    for step in range(10):
        batch.step(np.zeros((batch.num_envs, ACTION_SIZE)))
        if step in (0, 9):
            moved.append(np.linalg.norm(batch.geometry()[0] - start, axis=1))
    return [{"task": task.name, "posture": posture, "step": int(s), "lifted": bool(l), "penetration_m": d,
             "moved_1_m": float(m1), "moved_10_m": float(m10)}
            for s, l, d, m1, m10 in zip(steps, lifted, depth, *moved)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", default="duck-lift,mug-drink3,mouse-lift,cup-drink1,stamp-stamp1,airplane-fly1")
    parser.add_argument("--recipe", default="shaped", help="the recipe whose environment the starts run in")
    parser.add_argument("--starts", type=int, default=48, help="reference-state starts per task and posture")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default=None, help="write the JSON record here (default: nowhere)")
    args = parser.parse_args()
    rows = [row for task in resolve_tasks(args.tasks) for posture in POSTURES
            for row in measure(task, args.recipe, posture, args.starts, args.seed)]
    print(f"{args.starts} reference-state starts per task at action 0 ({args.recipe}): median hand-object penetration "
          "(mm) / object moved after 1 step / after 10 steps (mm), on resting | lifted reference frames")
    print(f"{'task':16s} {'posture':9s} {'resting':>24s} {'lifted':>24s}")
    for name in dict.fromkeys(r["task"] for r in rows):
        for posture in POSTURES:
            cells = []
            for lifted in (False, True):
                chosen = [r for r in rows if (r["task"], r["posture"], r["lifted"]) == (name, posture, lifted)]
                if not chosen:
                    cells.append(f"{'-':>24s}")
                    continue
                median = {k: 1000 * float(np.median([r[k] for r in chosen])) for k in ("penetration_m", "moved_1_m", "moved_10_m")}
                cells.append(f"{median['penetration_m']:6.1f} / {median['moved_1_m']:5.1f} / {median['moved_10_m']:5.1f} ({len(chosen):2d})"
                             .rjust(24))
            print(f"{name:16s} {posture:9s} " + " ".join(cells))
    write_record(args.out, rows)


if __name__ == "__main__":
    main()
