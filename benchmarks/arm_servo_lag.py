"""How far do the shoulder servos trail the arm path that action 0 asks for, with and without the velocity
feed-forward (``EnvConfig.arm_feedforward``)? A check of the action parameterisation, before any learning.

With ``arm_action="grasp"`` action 0 moves the shoulder's six position servos along a path: to the synthesised
grasp's arm while the object rests, then carrying that grasp with the reference object. A position servo trails
a ramp by tau = (kv + joint damping) / kp seconds (0.12-0.13 s on the MyoHand's critically damped servos, six
policy steps), so fast reference motions (the mug's drink: up to 0.2 rad per 20 ms step) leave the arm far behind
the path unless the policy learns to lead it. Here every action is 0 (hand at its action-0 excitation, the object
not held) and the benchmark reports, per task, the mean and worst distance of the six arm joints from the path,
measured against the path clipped into the joint ranges (a joint limit is not a lag), over the task's horizon.

    python benchmarks/arm_servo_lag.py [--tasks duck-lift,stamp-stamp1,mug-drink3,cup-drink1] [--recipe shaped-grasp-arm] [--out FILE]
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from myodex.bench import arm_path_config, write_record
from myodex.env import TrackingBatch
from myodex.env.observation import NUM_ARM
from myodex.tasks import resolve_tasks

FEEDFORWARDS = ("none", "velocity")


def path_errors(batch: TrackingBatch, path: np.ndarray) -> np.ndarray:
    """(horizon, 6) |q_arm - path| after each step of an all-zero-action episode of the batch's one task."""
    batch.observe()
    errors = []
    for _ in range(int(batch.horizon[0])):
        batch.step(np.zeros((1, batch.action_size)))
        errors.append(np.abs(batch.backend.qpos[0, :NUM_ARM] - path[min(int(batch.step_count[0]), len(path) - 1)]))
    return np.array(errors)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", default="duck-lift,stamp-stamp1,mug-drink3,cup-drink1")
    parser.add_argument("--recipe", default="shaped-grasp-arm", help="a recipe with arm_action 'object' or 'grasp'")
    parser.add_argument("--out", default=None, help="write the JSON record here (default: nowhere)")
    args = parser.parse_args()
    try:
        base = arm_path_config(args.recipe)
    except ValueError as error:
        parser.error(str(error))
    print(f"{'task':16s}" + "".join(f" | {f:>8s}: mean / worst (rad)" for f in FEEDFORWARDS) + " | mean ratio")
    rows = []
    for task in resolve_tasks(args.tasks):
        batches = {f: TrackingBatch([task], dataclasses.replace(base, arm_feedforward=f), seed=0) for f in FEEDFORWARDS}
        model = batches["none"].backend.models[0]  # the path action 0 follows without the lead, inside the joint ranges
        path = np.clip(batches["none"]._arm_base[0], *model.jnt_range[model.actuator_trnid[:NUM_ARM, 0]].T)
        row = {"task": task.name}
        for feedforward, batch in batches.items():
            errors = path_errors(batch, path)
            row[feedforward] = {"mean_rad": float(errors.mean()), "worst_rad": float(errors.max())}
        ratio = row["none"]["mean_rad"] / row["velocity"]["mean_rad"]
        rows.append(row)
        print(f"{task.name:16s}" + "".join(f" | {row[f]['mean_rad']:15.3f} / {row[f]['worst_rad']:.3f}" for f in FEEDFORWARDS)
              + f" | {ratio:9.1f}x", flush=True)
    write_record(args.out, {"recipe": args.recipe, "rows": rows})


if __name__ == "__main__":
    main()
