"""Which grasp can the MyoHand's muscles close from the pre-grasp? A grasp searched in excitation space.

The synthesised grasps (``env/grasp_synthesis``) are searched over joint angles; ``benchmarks/muscle_reach.py``
shows that on stamp-stamp1 even an idealised muscle servo cannot bring the little finger there. This
probe searches what the muscles *can* do instead: cross-entropy method over one constant excitation
vector (39 muscles, from the pre-grasp hold), simulated for ``--steps`` 20 ms steps from the pre-grasp
with the object on the table and the shoulder servos at the pre-grasp. Cost of the posture reached: the
synthesis's ``GraspCost`` (version v2: the thumb and two fingers within 2 mm, opposed by the surface
normals, no penetration) plus how far the object was pushed beyond 5 mm, plus 0.1 x the mean excitation.

Then the best excitation is tested open-loop: held while the arm carries the hand rigidly along the
reference object motion from the step where the reference leaves (``kinematics.object_following_arm``),
with the hand's excitations scaled by ``--squeeze`` factors about the pre-grasp hold. Prints the search
per iteration and one row per squeeze: S, highest lift, steps off the table, episode length.

    python benchmarks/muscle_grasp.py [--task stamp-stamp1] [--iterations 12] [--population 48] [--steps 20] \
        [--squeeze 1,1.5,2,3] [--out FILE]
"""

from __future__ import annotations

import argparse

import numpy as np

from myodex.bench import write_record
from myodex.env import EnvConfig, TrackingBatch
from myodex.env.grasp_synthesis import GraspCost
from myodex.env.kinematics import object_following_arm
from myodex.env.muscle_hold import last_resting_frame, robot_start, task_hold_activations
from myodex.env.observation import HAND_DOF, NUM_ARM
from myodex.robots import ARM_ROOT_JOINT, get_robot
from myodex.tasks import CONTROL_DT, get_task

PUSH_TOLERANCE = 0.005  # m the object may be pushed while the hand closes


def close_hand(batch: TrackingBatch, excitations: np.ndarray, arm: np.ndarray, steps: int) -> None:
    """From the pre-grasp, ``steps`` steps of constant ``excitations`` (one row per env), arm servos at ``arm``."""
    batch.reset(np.arange(batch.num_envs))
    ctrl = np.zeros((batch.num_envs, batch.backend.nu))
    ctrl[:, :NUM_ARM] = np.clip(arm, *batch._arm_ctrl_range.T)
    ctrl[:, NUM_ARM:] = excitations
    for _ in range(steps):
        batch.step_controls(ctrl)


def search(task, args) -> tuple[np.ndarray, dict]:
    config = EnvConfig(muscle_action="hold", num_threads=1, hand_fail_distance=10.0, object_fail_distance=10.0)
    batch = TrackingBatch([task] * args.population, config, seed=0)
    model = batch.backend.models[0]
    start = robot_start(task.name, config.physics, config.pregrasp)
    cost = GraspCost(model, start, model.body(task.object).id, get_robot("myohand"), "v2")
    mean = task_hold_activations(task.name, config.physics, config.pregrasp).copy()
    std = np.full(mean.size, 0.3)
    rng = np.random.default_rng(args.seed)
    best: tuple[float, np.ndarray, dict] = (np.inf, mean, {})
    for iteration in range(args.iterations):
        excitations = np.clip(mean + std * rng.standard_normal((args.population, mean.size)), 0.0, 1.0)
        excitations[0] = mean
        close_hand(batch, excitations, start[:NUM_ARM], args.steps)
        qpos, grip = batch.backend.qpos.copy(), batch.grip()
        pushed = np.linalg.norm(qpos[:, HAND_DOF:HAND_DOF + 3] - start[HAND_DOF:HAND_DOF + 3], axis=1)
        scored = []
        for i in range(args.population):
            value, parts = cost(qpos[i, :HAND_DOF])
            value += (max(pushed[i] - PUSH_TOLERANCE, 0.0) / PUSH_TOLERANCE) ** 2 + 0.1 * excitations[i].mean()
            scored.append((value, {**parts, "grip": float(grip[i]), "pushed_mm": 1000 * float(pushed[i])}))
        order = np.argsort([value for value, _ in scored])
        if scored[order[0]][0] < best[0]:
            best = (scored[order[0]][0], excitations[order[0]].copy(), scored[order[0]][1])
        elites = excitations[order[: args.population // 8]]
        mean, std = elites.mean(axis=0), np.maximum(elites.std(axis=0), 0.02)
        value, parts = scored[order[0]]
        print(f"  iteration {iteration + 1}/{args.iterations}: cost {value:.2f}, thumb {parts['thumb_mm']:.1f} mm, "
              f"fingers { {k: round(v, 1) for k, v in parts['fingers_mm'].items()} } mm, opposition "
              f"{np.round(parts['thumb_finger_cosine'], 2).tolist()}, grip sensors {parts['grip']}, "
              f"pushed {parts['pushed_mm']:.0f} mm", flush=True)
    return best[1], {"cost": best[0], **best[2]}


def carry(task, excitations: np.ndarray, args) -> list[dict]:
    """Close with ``excitations`` until the reference leaves, then squeeze and follow the reference with the arm."""
    config = EnvConfig(muscle_action="hold", num_threads=1)
    hold = task_hold_activations(task.name, config.physics, config.pregrasp)
    batch = TrackingBatch([task] * len(args.squeeze), config, seed=0)
    model = batch.backend.models[0]
    start = robot_start(task.name, config.physics, config.pregrasp)
    leave = max(last_resting_frame(task), args.steps)
    poses = task.reference.object_pose_at(np.arange(task.horizon + 1) * CONTROL_DT)
    ctrl = np.zeros((batch.num_envs, model.nu))
    ctrl[:, :NUM_ARM] = np.clip(start[:NUM_ARM], *batch._arm_ctrl_range.T)
    metrics: list[dict | None] = [None] * batch.num_envs
    arm = None
    squeezed = np.clip(hold + np.array(args.squeeze)[:, None] * (excitations - hold), 0.0, 1.0)
    for step in range(task.horizon):
        ctrl[:, NUM_ARM:] = excitations if step < leave else squeezed
        if step >= leave:
            if arm is None:
                arm = [object_following_arm(model, model.joint(ARM_ROOT_JOINT).id, q[:NUM_ARM], poses[0][leave:] +
                                            batch._object_rest, poses[1][leave:]) for q in batch.backend.qpos]
            ctrl[:, :NUM_ARM] = np.clip([a[min(step + 1 - leave, len(a) - 1)] for a in arm], *batch._arm_ctrl_range.T)
        result = batch.step_controls(ctrl)
        for i in np.flatnonzero(result.terminated | result.truncated):
            if metrics[i] is None:
                metrics[i] = batch.episode_metrics(i)
        if all(m is not None for m in metrics):
            break
    return [{"squeeze": s, **{k: m[k] for k in ("success", "max_lift", "steps_off_table", "episode_length")}}
            for s, m in zip(args.squeeze, metrics) if m is not None]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", default="stamp-stamp1")
    parser.add_argument("--iterations", type=int, default=12)
    parser.add_argument("--population", type=int, default=48)
    parser.add_argument("--steps", type=int, default=20, help="20 ms steps the hand closes for")
    parser.add_argument("--squeeze", default="1,1.5,2,3", type=lambda s: [float(x) for x in s.split(",")])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default=None, help="write the JSON record here (default: nowhere)")
    args = parser.parse_args()
    task = get_task(args.task)
    excitations, grasp = search(task, args)
    rows = carry(task, excitations, args)
    print(f"{task.name}: excitation-space grasp after {args.steps} steps: thumb {grasp['thumb_mm']:.1f} mm, fingers "
          f"{ {k: round(v, 1) for k, v in grasp['fingers_mm'].items()} } mm, opposition "
          f"{np.round(grasp['thumb_finger_cosine'], 2).tolist()}, pushed {grasp['pushed_mm']:.0f} mm")
    print(f"{'squeeze':>7s} {'S':>6s} {'max lift':>9s} {'off table':>9s} {'length':>7s}")
    for row in rows:
        print(f"{row['squeeze']:7.1f} {row['success']:6.3f} {100 * row['max_lift']:7.1f}cm {row['steps_off_table']:9d} "
              f"{row['episode_length']:3d}/{task.horizon}")
    write_record(args.out, {"task": task.name, "settings": vars(args), "grasp": grasp,
                            "excitations": excitations.tolist(), "carry": rows})


if __name__ == "__main__":
    main()
