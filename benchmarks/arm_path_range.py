"""Does action 0's arm path stay where the arm can go? A kinematic check of ``arm_path``, before any learning.

With ``arm_action="grasp"`` the shoulder's action-0 targets carry the synthesised grasp rigidly along the
reference object motion. Solved for the hand's pose alone ("rigid"), those targets leave the arm's joint
ranges (the MyoHand servos' control ranges are wider: ARTx's is [-0.75, 0.5] m on a [-0.25, 0.25] m slide), so
the arm stops at a limit and the object leaves its path; "in-range" solves those poses within the arm's reach
(each servo's control range within its joint's range), the object's position first
(``kinematics.carry_within_range``). For each task and path this reports
- the steps whose targets, as the path asks for them (before the clip to the control ranges), leave that reach,
  and how far they go past the joint ranges at worst;
- with the arm at its targets clipped into its reach (the best a servo can do) and the object held rigidly as
  grasped on the last resting frame: the fraction of carried frames with the object within the success distance
  (1 cm: an upper bound on S from those frames for a policy that keeps the grasp rigid and its arm at action 0;
  the wrist and the residual action can do more), the worst position and the mean orientation error there;
and, per task, how far the demonstrated arm (the reference's ``robot`` trajectory, MyoHand joints) goes past the
joint ranges.

    python benchmarks/arm_path_range.py [--tasks myodex14] [--recipe shaped-grasp-arm-annealed] [--out FILE]
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from myodex import rotations
from myodex.bench import arm_path_config, write_record
from myodex.env import TrackingBatch
from myodex.env.kinematics import ArmFrame
from myodex.env.muscle_hold import last_resting_frame
from myodex.env.observation import NUM_ARM
from myodex.tasks import resolve_tasks
from myodex.tasks.registry import CONTROL_DT

PATHS = ("rigid", "in-range")
SUCCESS_DISTANCE = 0.01  # m, the paper's


def past_range(arm: np.ndarray, joint_range: np.ndarray) -> dict[str, float]:
    """How far joint values (T, 6: 3 slides, 3 hinges) go past ``joint_range`` (6, 2) at worst."""
    excess = np.maximum(arm - joint_range[:, 1], joint_range[:, 0] - arm).clip(min=0).max(axis=0)
    return {"slides_m": float(excess[:3].max()), "hinges_rad": float(excess[3:].max())}


def path_errors(batch: TrackingBatch, task) -> dict:
    """Where the object held rigidly by the arm at its clipped targets lands on the carried frames."""
    model = batch.backend.models[0]
    joints = model.actuator_trnid[:NUM_ARM, 0]
    low, high = batch._arm_reach.T
    # the path as asked for, before the clip to the servos' control ranges; the scored steps'
    asked = batch._arm_path(task, batch._init_qpos[0, :NUM_ARM], batch._target_pos[0], batch._target_quat[0])
    asked = asked[1:task.horizon + 1]
    path = np.clip(batch._arm_base[0], low, high)
    rest = last_resting_frame(task)
    steps = np.arange(rest, task.horizon + 1)
    pos, quat = batch._target_pos[0] + batch._object_rest, batch._target_quat[0]
    held_pos, held_quat = ArmFrame.of(model, joints[0]).holding(path[rest], pos[rest], quat[rest])(path[steps])
    position = np.linalg.norm(held_pos - pos[steps], axis=1)
    outside = (asked < low - 1e-9) | (asked > high + 1e-9)
    return {"steps_outside": int(outside.any(axis=1).sum()), "past_joint_range": past_range(asked, model.jnt_range[joints]),
            "carried_frames": int(len(steps)), "within": float(np.mean(position < SUCCESS_DISTANCE)),
            "worst_cm": float(100 * position.max()),
            "mean_orientation_deg": float(np.degrees(rotations.angle_between(held_quat, quat[steps]).mean()))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", default="myodex14")
    parser.add_argument("--recipe", default="shaped-grasp-arm-annealed", help="a recipe with arm_action 'object' or 'grasp'")
    parser.add_argument("--out", default=None, help="write the JSON record here (default: nowhere)")
    args = parser.parse_args()
    try:
        base = arm_path_config(args.recipe)
    except ValueError as error:
        parser.error(str(error))
    print(f"{'task':20s} | demo arm past range (m / rad)" + "".join(
        f" | {p}: steps outside the reach, past the joint range (m / rad), within 1 cm of carried, worst cm, mean deg" for p in PATHS))
    rows = []
    for task in resolve_tasks(args.tasks):
        batches = {p: TrackingBatch([task], dataclasses.replace(base, arm_path=p), seed=0) for p in PATHS}
        model = batches["rigid"].backend.models[0]
        row = {"task": task.name, "horizon": int(task.horizon), **{p: path_errors(batch, task) for p, batch in batches.items()}}
        demo = "-"  # the references' robot trajectories are MyoHand joints
        if base.robot == "myohand":
            demonstrated = task.reference.hand_qpos_at(np.arange(1, task.horizon + 1) * CONTROL_DT)[:, :NUM_ARM]
            row["demonstrated_past_joint_range"] = past_range(demonstrated, model.jnt_range[model.actuator_trnid[:NUM_ARM, 0]])
            demo = "{slides_m:.3f} / {hinges_rad:.3f}".format(**row["demonstrated_past_joint_range"])
        rows.append(row)
        print(f"{task.name:20s} | {demo:>29s}" + "".join(
            f" | {row[p]['steps_outside']:3d}/{task.horizon:3d} {row[p]['past_joint_range']['slides_m']:6.3f} / "
            f"{row[p]['past_joint_range']['hinges_rad']:5.3f} {row[p]['within']:5.2f} of {row[p]['carried_frames']:3d} "
            f"{row[p]['worst_cm']:6.1f} {row[p]['mean_orientation_deg']:6.1f}" for p in PATHS), flush=True)
    for path in PATHS:
        print(f"mean within 1 cm, {path}: {np.mean([r[path]['within'] for r in rows]):.3f}")
    write_record(args.out, {"recipe": args.recipe, "rows": rows})


if __name__ == "__main__":
    main()
