"""Does a zero action hold the Adroit at its retargeted pre-grasp? Drift per task after N steps.

    python benchmarks/adroit_hold.py [--tasks all] [--steps 25] [--adroit-arm tcdm|stiff] [--adroit-fingers tcdm|stiff]

Prints, per task and summarised, the largest arm-slide drift (mm), the largest hand-joint drift (rad)
and how far the object moved (mm) after ``--steps`` 20 ms steps of action 0 (``position_action=
"pregrasp"``: the servos hold the pre-grasp targets; the object stays free under gravity and contact).
"""

from __future__ import annotations

import argparse

import numpy as np

from myodex.env import EnvConfig, TrackingBatch
from myodex.physics import AdroitArm, AdroitFingers, PhysicsConfig
from myodex.robots import adroit_pregrasps
from myodex.tasks import resolve_tasks


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", default="all")
    parser.add_argument("--steps", type=int, default=25)
    parser.add_argument("--adroit-arm", default=PhysicsConfig().adroit_arm, choices=AdroitArm.__args__, help="PhysicsConfig.adroit_arm")
    parser.add_argument("--adroit-fingers", default=PhysicsConfig().adroit_fingers, choices=AdroitFingers.__args__,
                        help="PhysicsConfig.adroit_fingers")
    args = parser.parse_args()
    tasks = [t for t in resolve_tasks(args.tasks) if t.name in adroit_pregrasps()]
    physics = PhysicsConfig(adroit_arm=args.adroit_arm, adroit_fingers=args.adroit_fingers)
    batch = TrackingBatch(tasks, EnvConfig(robot="adroit", physics=physics), seed=0)
    start = batch.backend.qpos.copy()
    failed = np.zeros(batch.num_envs, dtype=bool)
    for _ in range(args.steps):
        failed |= batch.step(np.zeros((batch.num_envs, batch.action_size))).physics_failure
    qpos = batch.backend.qpos
    arm = 1000 * np.abs(qpos[:, :3] - start[:, :3]).max(axis=1)
    hand = np.abs(qpos[:, 6:30] - start[:, 6:30]).max(axis=1)
    moved = 1000 * np.linalg.norm(qpos[:, 30:33] - start[:, 30:33], axis=1)
    for i, task in enumerate(tasks):
        print(f"{task.name:26s} arm {arm[i]:5.2f} mm  hand {hand[i]:5.3f} rad  object {moved[i]:6.2f} mm"
              + ("  PHYSICS FAILURE" if failed[i] else ""))
    print(f"{len(tasks)} tasks, {args.steps} steps at action 0: arm median/worst {np.median(arm):.2f}/{arm.max():.2f} mm, "
          f"hand joints median/worst {np.median(hand):.3f}/{hand.max():.3f} rad, object median/worst "
          f"{np.median(moved):.2f}/{moved.max():.2f} mm, object > 5 mm: {int((moved > 5).sum())}, "
          f"physics failures: {int(failed.sum())}")


if __name__ == "__main__":
    main()
