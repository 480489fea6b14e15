"""Does action 0's arm path stay where the arm can go? A kinematic check of ``arm_path``, before any learning.

With ``arm_action="grasp"`` the shoulder's action-0 targets carry the synthesised grasp rigidly along the
reference object motion. Solved for the hand's pose alone ("rigid"), those targets leave the arm's joint
ranges (the servos' control ranges are wider: ARTx's is [-0.75, 0.5] m on a [-0.25, 0.25] m slide), so the
arm stops at a limit and the object leaves its path; "in-range" solves those poses within the ranges, the
object's position first (``kinematics.carry_within_range``). For each task and path this puts the arm at its
targets clipped into its reach (the servos' control ranges within the joint ranges: the best a servo can do), holds
the object rigidly as grasped on the last resting frame, and reports the steps whose targets leave that reach or sit
at its edge (the Adroit's control ranges are the narrower, so its rigid targets are clipped at them), the fraction of carried frames with
the held object within the success distance (1 cm: an upper bound on S from the carried frames for a policy
that keeps the grasp rigid and its arm at action 0; the wrist and the residual action can do more), and the
worst position and mean orientation errors there.

    python benchmarks/arm_path_range.py [--tasks myodex14] [--recipe shaped-grasp-arm-annealed] [--out FILE]
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from myodex import rotations
from myodex.bench import write_record
from myodex.env import TrackingBatch
from myodex.env.kinematics import ArmFrame
from myodex.env.muscle_hold import last_resting_frame
from myodex.env.observation import NUM_ARM
from myodex.rl.recipes import get_recipe
from myodex.tasks import resolve_tasks

PATHS = ("rigid", "in-range")
SUCCESS_DISTANCE = 0.01  # m, the paper's


def path_errors(batch: TrackingBatch, task) -> dict[str, float]:
    """Where the object held rigidly by the arm at its clipped targets lands on the carried frames."""
    model = batch.backend.models[0]
    joints = model.actuator_trnid[:NUM_ARM, 0]
    low, high = batch._arm_reach.T  # the servos' control ranges within the joint ranges
    targets = batch._arm_base[0]
    path = np.clip(targets, low, high)
    rest, steps = last_resting_frame(task), np.arange(last_resting_frame(task), task.horizon + 1)
    pos = batch._target_pos[0] + batch._object_rest
    quat = batch._target_quat[0]
    carried = ArmFrame.of(model, joints[0]).holding(path[rest], pos[rest], quat[rest])
    held_pos, held_quat = carried(path[steps])
    position = np.linalg.norm(held_pos - pos[steps], axis=1)
    orientation = rotations.angle_between(held_quat, quat[steps])
    scored = targets[1:task.horizon + 1]  # at a limit: clipped there (the in-range path keeps a margin inside)
    outside = (scored <= low + 1e-9) | (scored >= high - 1e-9)
    return {"steps_outside": int(outside.any(axis=1).sum()), "carried_frames": int(len(steps)),
            "within": float(np.mean(position < SUCCESS_DISTANCE)), "worst_cm": float(100 * position.max()),
            "mean_orientation_deg": float(np.degrees(orientation.mean()))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", default="myodex14")
    parser.add_argument("--recipe", default="shaped-grasp-arm-annealed", help="a recipe with arm_action 'object' or 'grasp'")
    parser.add_argument("--out", default=None, help="write the JSON record here (default: nowhere)")
    args = parser.parse_args()
    base = dataclasses.replace(get_recipe(args.recipe).env_config(), num_threads=1).for_evaluation(0.0)
    if base.arm_action == "pregrasp":
        parser.error(f"recipe {args.recipe!r} holds the arm at the pre-grasp (arm_action='pregrasp'): there is no path")
    print(f"{'task':20s} | steps" + "".join(f" | {p}: steps at/past reach, carried frames within 1 cm, worst cm, mean deg"
                                            for p in PATHS))
    rows = []
    for task in resolve_tasks(args.tasks):
        row = {"task": task.name}
        for path in PATHS:
            row[path] = path_errors(TrackingBatch([task], dataclasses.replace(base, arm_path=path), seed=0), task)
        rows.append(row)
        print(f"{task.name:20s} | {task.horizon:5d}" + "".join(
            f" | {row[p]['steps_outside']:4d} {row[p]['within']:5.2f} of {row[p]['carried_frames']:3d} "
            f"{row[p]['worst_cm']:6.1f} {row[p]['mean_orientation_deg']:6.1f}" for p in PATHS), flush=True)
    for path in PATHS:
        print(f"mean within 1 cm, {path}: {np.mean([r[path]['within'] for r in rows]):.3f}")
    write_record(args.out, {"recipe": args.recipe, "rows": rows})


if __name__ == "__main__":
    main()
