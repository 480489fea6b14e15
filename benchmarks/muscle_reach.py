"""Can the MyoHand's muscles take the hand from the pre-grasp to the grasp start levels at all?

The near-grasp starts (``grasp_init``) put arm and hand part of the way from the pre-grasp to a grasp by
interpolating joint angles: a posture the muscles may never produce from the pre-grasp. This probe
drives the hand toward each level's posture with an idealised muscle servo, with the object moved 1 m
away (so that no contact blocks the fingers): every 20 ms, the activations whose generalised force on the
23 hand joints is nearest ``kp (q_target - q) - kd dq`` at the current state (``muscle_hold.muscle_gains``
and ``activations_for``: moment arms and force-length-velocity curves from MuJoCo, bounded least squares),
applied as excitations; the shoulder servos track the level's arm posture. The target moves from the
pre-grasp to the level along a minimum-jerk path over ``--ramp`` steps, then holds.

Per row: the hand's joint-space distance (rad) to the level's posture at the start and after
``--steps`` steps, the same over all hand joints but the little finger's, and the three hand joints
farthest from it. The first row (the pre-grasp itself)
shows how close the servo holds a posture the hand starts at.

    python benchmarks/muscle_reach.py [--task stamp-stamp1] [--levels 0.2,0.4,0.5,0.7,1.0] [--levels-of 10] \
        [--synthesis v1] [--kp 3] [--kd 0.05] [--ramp 15] [--steps 40] [--out FILE]
"""

from __future__ import annotations

import argparse

import numpy as np

from myodex.bench import write_record
from myodex.env import EnvConfig, TrackingBatch
from myodex.env.grasp_synthesis import SYNTHESIS_VERSIONS
from myodex.env.kinematics import minimum_jerk
from myodex.env.muscle_hold import activations_for, grasp_start_levels, grasp_starts, muscle_gains, robot_start
from myodex.env.observation import HAND_DOF, NUM_ARM
from myodex.tasks import get_task

HAND = slice(NUM_ARM, HAND_DOF)


def servo_to(task, target: np.ndarray, args) -> dict:
    """Drive the hand from the pre-grasp toward ``target`` (nq,) with the object out of reach."""
    config = EnvConfig(muscle_action="hold", num_threads=1, hand_fail_distance=10.0, object_fail_distance=10.0)
    batch = TrackingBatch([task], config, seed=0)
    model = batch.backend.models[0]
    away = batch.backend.qpos[0].copy()
    away[HAND_DOF] += 1.0  # the object 1 m along x: nothing to touch
    batch.backend.set_state(np.array([0]), away[None])
    start = away.copy()
    goal = target.copy()
    goal[HAND_DOF:] = away[HAND_DOF:]
    initial = float(np.linalg.norm((start - goal)[HAND]))
    ctrl = np.zeros((1, model.nu))
    for step in range(args.steps):
        phase = min(1.0, (step + 1) / args.ramp)
        wanted = start + minimum_jerk(phase) * (goal - start)
        q, dq = batch.backend.qpos[0].copy(), batch.backend.qvel[0].copy()
        gain, rest = muscle_gains(model, q, HAND, dq)
        ctrl[0, NUM_ARM:] = activations_for(gain, rest, args.kp * (wanted - q)[HAND] - args.kd * dq[HAND])
        ctrl[0, :NUM_ARM] = np.clip(wanted[:NUM_ARM], *batch._arm_ctrl_range.T)
        batch.step_controls(ctrl)
    error = (batch.backend.qpos[0] - goal)[HAND]
    names = [model.joint(j).name for j in range(NUM_ARM, HAND_DOF)]
    worst = [(names[j], round(float(error[j]), 3)) for j in np.argsort(-np.abs(error))[:3]]
    others = [j for j, name in enumerate(names) if "5_" not in name]  # all but the little finger's
    return {"initial_rad": initial, "final_rad": float(np.linalg.norm(error)), "worst_joints": worst,
            "final_without_little_rad": float(np.linalg.norm(error[others])),
            "initial_without_little_rad": float(np.linalg.norm((start - goal)[HAND][others]))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", default="stamp-stamp1")
    parser.add_argument("--levels", default="0.2,0.4,0.5,0.7,1.0", help="fractions of the way to the grasp")
    parser.add_argument("--levels-of", type=int, default=10, help="grasp_levels the fractions are taken from")
    parser.add_argument("--synthesis", default=EnvConfig.grasp_synthesis, choices=SYNTHESIS_VERSIONS)
    parser.add_argument("--kp", type=float, default=3.0, help="servo stiffness, N m / rad")
    parser.add_argument("--kd", type=float, default=0.05, help="servo damping, N m s / rad")
    parser.add_argument("--ramp", type=int, default=15, help="20 ms steps from the pre-grasp to the target")
    parser.add_argument("--steps", type=int, default=40)
    parser.add_argument("--out", default=None, help="write the JSON record here (default: nowhere)")
    args = parser.parse_args()
    task, config = get_task(args.task), EnvConfig()
    ladder = grasp_start_levels(args.levels_of)
    levels = [float(x) for x in args.levels.split(",")]
    unknown = [x for x in levels if not any(abs(x - level) < 1e-9 for level in ladder)]
    if unknown:
        parser.error(f"--levels {unknown} are not among the {args.levels_of} levels {ladder}; change --levels-of")
    starts = grasp_starts(task.name, config.physics, config.pregrasp, "synthesised", "myohand", args.levels_of,
                          args.synthesis)
    rows = [{"level": 0.0, **servo_to(task, robot_start(task.name, config.physics, config.pregrasp), args)}]
    for level in levels:
        index = min(range(len(ladder)), key=lambda i: abs(ladder[i] - level))
        rows.append({"level": level, **servo_to(task, starts[index], args)})
    print(f"{task.name}: idealised muscle servo (kp {args.kp}, kd {args.kd}) from the pre-grasp, object away, "
          f"{args.steps} steps")
    print(f"{'level':>5s} {'start':>7s} {'end':>7s} {'start, no little finger':>24s} {'end':>5s}  farthest hand joints (rad)")
    for row in rows:
        print(f"{row['level']:5.2f} {row['initial_rad']:7.2f} {row['final_rad']:7.2f} "
              f"{row['initial_without_little_rad']:24.2f} {row['final_without_little_rad']:5.2f}  {row['worst_joints']}")
    write_record(args.out, {"task": task.name, "settings": vars(args), "rows": rows})


if __name__ == "__main__":
    main()
