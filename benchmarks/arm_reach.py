"""Can the shoulder carry the object along its reference? A feasibility check of the action
parameterisation, before any learning.

The shoulder (3 slides + 3 hinges) is position-servoed to ``pre-grasp + a * arm_action_scale * half
range`` with the action ``a`` in [-1, 1], so only a box around the pre-grasp is reachable. For each
scored reference frame this holds the demonstrated grasp (hand joints as in the reference ``robot``
posture, the object rigid in the wrist frame as demonstrated) and finds the shoulder joints inside that
box that bring the object closest to its reference pose (bounded least squares; 1 rad of orientation
counts as 1 cm). It reports the fraction of frames the object can be brought within the success
distance (1 cm), an upper bound on S for a policy that keeps the demonstrated grasp, and the worst
frame's position error, per task and scale. (Another grasp could reach other poses; the demonstrated
one is the grasp every shaping term and the reference-state init point to.)

    python benchmarks/arm_reach.py [--tasks myodex14] [--scales 0.25,0.5,1] [--out FILE]
"""

from __future__ import annotations

import argparse

import mujoco
import numpy as np
from scipy.optimize import least_squares

from myodex import rotations
from myodex.bench import write_record
from myodex.env import EnvConfig, TrackingBatch
from myodex.env.kinematics import ORIENTATION_LENGTH  # position first, as the success metric
from myodex.env.observation import NUM_ARM
from myodex.tasks import resolve_tasks
from myodex.tasks.registry import CONTROL_DT



def reachable_errors(batch: TrackingBatch, task, scale: float) -> np.ndarray:
    """Per scored frame 1..horizon: the object's closest position error (m) with the demonstrated grasp
    and the shoulder in the box of ``scale``."""
    model = batch.backend.models[0]
    data = mujoco.MjData(model)
    wrist = model.body(batch.robot.wrist_body).id
    joints = model.actuator_trnid[:NUM_ARM, 0]
    low, high = model.jnt_range[joints].T
    base = batch.robot.pregrasp(task.name, batch.config)[:NUM_ARM]
    low, high = np.maximum(low, base - scale * (high - low) / 2), np.minimum(high, base + scale * (high - low) / 2)
    times = np.arange(1, task.horizon + 1) * CONTROL_DT
    hands = task.reference.hand_qpos_at(times)
    object_pos, object_quat = task.reference.object_pose_at(times)
    body = model.body(task.object)
    if not np.allclose(body.quat, [1, 0, 0, 0]):
        raise ValueError(f"object '{task.object}': expected an unrotated object body")
    object_pos = object_pos + body.pos  # the reference is in the object-joint frame; the wrist in the world

    def wrist_pose(qpos):
        data.qpos[:len(qpos)] = qpos
        mujoco.mj_kinematics(model, data)
        return data.xpos[wrist].copy(), data.xmat[wrist].reshape(3, 3).copy()

    errors = []
    for hand, target_pos, target_quat in zip(hands, object_pos, object_quat):
        target_rot = rotations.to_matrix(target_quat)
        wrist_pos, wrist_rot = wrist_pose(hand)  # the demonstrated grasp: object pose in the wrist frame
        grasp_pos, grasp_rot = wrist_rot.T @ (target_pos - wrist_pos), wrist_rot.T @ target_rot

        def residual(arm):
            pos, rot = wrist_pose(np.concatenate([arm, hand[NUM_ARM:]]))
            relative = (rot @ grasp_rot).T @ target_rot
            angle = np.arccos(np.clip((np.trace(relative) - 1) / 2, -1.0, 1.0))
            return np.append(pos + rot @ grasp_pos - target_pos, ORIENTATION_LENGTH * angle)

        fit = least_squares(residual, np.clip(hand[:NUM_ARM], low, high), bounds=(low, high + 1e-12))
        errors.append(np.linalg.norm(fit.fun[:3]))
    return np.array(errors)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", default="myodex14")
    parser.add_argument("--scales", default="0.25,0.5,1", help="arm_action_scale values (fractions of the half range)")
    parser.add_argument("--out", default=None, help="write the JSON record here (default: nowhere)")
    args = parser.parse_args()
    scales = [float(s) for s in args.scales.split(",")]
    config = EnvConfig(num_threads=1)
    print(f"{'task':20s}" + "".join(f" | scale {s:<4g} S bound  worst" for s in scales))
    rows = []
    for task in resolve_tasks(args.tasks):
        batch = TrackingBatch([task], config, seed=0)
        row = {"task": task.name, "scales": {}}
        for scale in scales:
            errors = reachable_errors(batch, task, scale)
            row["scales"][str(scale)] = {"success_bound": float(np.mean(errors < config.success_distance)),
                                         "worst_position_error_m": float(errors.max())}
        rows.append(row)
        print(f"{task.name:20s}" + "".join(f" | {r['success_bound']:13.2f} {100 * r['worst_position_error_m']:5.1f}cm"
                                           for r in row["scales"].values()), flush=True)
    write_record(args.out, {"orientation_weight_m_per_rad": ORIENTATION_LENGTH,
                            "success_distance_m": config.success_distance, "rows": rows})


if __name__ == "__main__":
    main()
