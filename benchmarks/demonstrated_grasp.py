"""How far is the demonstrated grasp from where an episode starts, and what do the hand-pose terms pay there?

For each scored reference frame it compares the demonstrated hand (the reference ``robot`` joints) with the
task's pre-grasp: how far the demonstration leaves the hand's joint ranges (norm over the 23 hand joints of
the part outside them), the distance from the pre-grasp to the demonstration as given and clipped into the
ranges, and what a hand held at the pre-grasp earns from myosuite's squared pose term
exp(-5 |q - q_demo|^2) (all 29 joints, unclipped; the ``hand_pose`` term) and from the broad term
exp(-|q_hand - q_demo_clipped|) (the ``coarse_hand_pose`` term at its default sharpness). Medians over the
scored frames. ``--figure`` also renders, per task, the pre-grasp beside the clipped demonstrated grasp
(object on its reference) at the first frame whose reference is lifted.

    python benchmarks/demonstrated_grasp.py [--tasks myodex14] [--figure FILE.png] [--out FILE.json]
"""

from __future__ import annotations

import argparse

import numpy as np

from myodex.bench import write_record
from myodex.env import EnvConfig, RewardConfig, TrackingBatch
from myodex.env.observation import NUM_ARM
from myodex.tasks import resolve_tasks
from myodex.tasks.registry import CONTROL_DT


def joint_range(batch: TrackingBatch) -> np.ndarray:
    """(29, 2) arm and hand joint ranges of the batch's scene."""
    return batch.backend.models[0].jnt_range[:batch.robot.robot_dofs]


def grasp_distances(batch: TrackingBatch, task) -> dict[str, float]:
    """Medians over the scored frames 1..horizon (see the module docstring)."""
    reward = RewardConfig()
    ranges = joint_range(batch)
    pregrasp = batch.robot.pregrasp(task.name, batch.config)[:batch.robot.robot_dofs]
    demonstrated = task.reference.hand_qpos_at(np.arange(1, task.horizon + 1) * CONTROL_DT)
    reachable = np.clip(demonstrated, *ranges.T)
    hand = slice(NUM_ARM, None)
    at_limit = np.isclose(reachable, ranges[:, 0]) | np.isclose(reachable, ranges[:, 1])
    given = np.linalg.norm((demonstrated - pregrasp)[:, hand], axis=1)
    clipped = np.linalg.norm((reachable - pregrasp)[:, hand], axis=1)
    return {
        "outside_ranges_rad": float(np.median(np.linalg.norm((demonstrated - reachable)[:, hand], axis=1))),
        "hand_joints_at_a_limit": float(np.median(at_limit[:, hand].sum(axis=1))),
        "distance_given_rad": float(np.median(given)),
        "distance_clipped_rad": float(np.median(clipped)),
        "hand_pose_term": float(np.median(np.exp(-reward.hand_pose_sharpness
                                                 * np.sum(np.square(demonstrated - pregrasp), axis=1)))),
        "coarse_hand_pose_term": float(np.median(np.exp(-reward.coarse_hand_pose_sharpness * clipped))),
    }


def render_pairs(tasks, config: EnvConfig, path: str) -> None:
    """Per task one row: the pre-grasp, and the clipped demonstrated grasp at the first lifted frame."""
    import imageio.v2 as imageio

    from myodex import rotations
    from myodex.render import EpisodeRenderer

    rows = []
    for task in tasks:
        batch = TrackingBatch([task], config, seed=0)
        times = np.arange(1, task.horizon + 1) * CONTROL_DT
        heights = task.reference.object_pose_at(times)[0][:, 2] - task.reference.init_object_pos[2]
        step = 1 + int(np.argmax(heights >= config.reward.lift_height))
        target_pos, target_quat = batch.target_pose(np.array([step]))
        renderer = EpisodeRenderer(task, config.physics, 300, 240)
        start = renderer.frame(batch.backend.qpos[0].copy(), target_pos[0], target_quat[0])
        grasp = batch.backend.qpos[0].copy()
        grasp[:batch.robot.robot_dofs] = np.clip(task.reference.hand_qpos_at(step * CONTROL_DT), *joint_range(batch).T)
        grasp[batch.robot.robot_dofs:] = np.concatenate([target_pos[0], rotations.to_intrinsic_xyz(target_quat)[0]])
        rows.append(np.concatenate([start, renderer.frame(grasp, target_pos[0], target_quat[0])], axis=1))
        renderer.close()
        print(f"{task.name}: figure row at frame {step}")
    imageio.imwrite(path, np.concatenate(rows, axis=0))
    print(f"wrote {path}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", default="myodex14")
    parser.add_argument("--figure", default=None, help="also render pre-grasp | demonstrated grasp per task here")
    parser.add_argument("--out", default=None, help="write the JSON record here (default: nowhere)")
    args = parser.parse_args()
    config = EnvConfig(num_threads=1)
    tasks = resolve_tasks(args.tasks)
    header = ("outside ranges", "joints at limit", "dist given", "dist clipped", "squared term", "coarse term")
    print(f"{'task':20s} | " + " | ".join(header))
    rows = []
    for task in tasks:
        row = {"task": task.name, **grasp_distances(TrackingBatch([task], config, seed=0), task)}
        rows.append(row)
        values = list(row.values())[1:]
        print(f"{task.name:20s} | {values[0]:10.2f} rad | {values[1]:15.0f} | {values[2]:6.2f} rad | "
              f"{values[3]:8.2f} rad | {values[4]:12.0e} | {values[5]:11.2f}", flush=True)
    write_record(args.out, {"rows": rows})
    if args.figure:
        render_pairs(tasks, config, args.figure)


if __name__ == "__main__":
    main()
