"""Lift-tested grasps: a kinematic grasp moved until the simulated hand closes on the object and lifts it.

``grasp_synthesis`` places the thumb and two fingers on the object's surface without simulating anything. On the
Adroit that is not enough: closed from the pre-grasp along the action-0 path (``hand_action="grasp"``), its v2
grasps hold the duck through a carry but push the toothpaste, the mouse and the flashlight away before they close
(``benchmarks/adroit_scripted_grasp.py``: no digit touches them when the carry starts). This search keeps what a
learner's action 0 does and tests it: each candidate is the kinematic grasp plus an offset of every robot joint's
target, played as the action-0 path (the arm and hand from the pre-grasp to the candidate over the task's resting
frames, minimum jerk, the hand's targets ``SQUEEZE`` of that step past it as ``EnvConfig.hand_squeeze``'s default),
then the arm raised ``LIFT_M`` straight up and held. A cross-entropy search over the offsets, one batch of
simulations per iteration, scores the mean height of the object over the hold (capped at ``LIFT_M``; half of it on a
step it still touches the table, a long object tipped up at one end, which leads the search toward a lift) minus
``PUSH_WEIGHT`` x how far the closing pushed it sideways. Position servos only: a muscle's excitation does not
name a joint target to offset.
"""

from __future__ import annotations

import numpy as np

from myodex.env.kinematics import minimum_jerk
from myodex.env.observation import NUM_ARM

SQUEEZE = 1.0  # the hand's targets this fraction of the step past the candidate (EnvConfig.hand_squeeze's default)
LIFT_M = 0.10  # m the arm raises the closed hand
LIFT_STEPS, HOLD_STEPS = 15, 10  # policy steps of the raise (minimum jerk) and of the hold that is scored
ON_TABLE_CREDIT = 0.5  # a hold step's height counts this much while the object still touches the table (tipped up)
PUSH_WEIGHT = 5.0  # score per m the object is pushed sideways while the hand closes
SUBSTEPS = 5  # MuJoCo steps per 20 ms: the 4 ms step of the Adroit learners (--env substeps=5)
UP = 1  # the Adroit's ARTy slide moves the hand up (world z)
SEARCH = {"population": 64, "iterations": 10, "elites": 8, "translation_std": 0.02, "rotation_std": 0.05,
          "hand_std": 0.4, "min_std": 0.003}


def lift_tested_grasp(task_name: str, physics, pregrasp: str, robot: str, grasp: np.ndarray,
                      seed: int = 0) -> tuple[np.ndarray, dict]:
    """(nq,) ``grasp`` with its robot joints moved to the best close-and-lift found (``grasp`` itself where no
    candidate lifts), and the test's parts: ``lift_cm`` (mean height over the hold, halved while on the table),
    ``push_cm``, ``kinematic_lift_cm`` (``grasp``'s own) and ``score``. Deterministic for a seed; 10-35 s per task."""
    from myodex.env.config import EnvConfig
    from myodex.env.muscle_hold import last_resting_frame, robot_start
    from myodex.env.tracking import TrackingBatch
    from myodex.robots import get_robot
    from myodex.tasks import get_task

    hand = get_robot(robot)
    if hand.muscles:
        raise ValueError(f"the lift test offsets position servos' targets; the {robot}'s hand is driven by muscles: "
                         "use robot='adroit', or a kinematic grasp_synthesis version (v1-v5)")
    task, population = get_task(task_name), SEARCH["population"]
    config = EnvConfig(robot=robot, physics=physics, pregrasp=pregrasp, substeps=SUBSTEPS)
    batch = TrackingBatch([task] * population, config, seed=seed)
    dofs = hand.robot_dofs
    start = robot_start(task_name, physics, pregrasp, robot)[:dofs]
    arrive = last_resting_frame(task)
    low, high = batch._ctrl_range.T

    def close_and_lift(offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Score, lift (m) and push (m) of each candidate (population, dofs)."""
        batch.reset(np.arange(population))
        target = grasp[None, :dofs] + offsets
        closed = target.copy()
        closed[:, NUM_ARM:] += SQUEEZE * (target[:, NUM_ARM:] - start[NUM_ARM:])
        rest = batch.backend.qpos[:, dofs:dofs + 3].copy()
        heights = []
        for step in range(arrive + LIFT_STEPS + HOLD_STEPS):
            wanted = start + minimum_jerk(min(step / arrive, 1.0)) * (closed - start)
            wanted[:, UP] += LIFT_M * minimum_jerk(min(max(step - arrive, 0) / LIFT_STEPS, 1.0))
            batch.backend.step(np.clip(wanted[:, batch._actuated_qpos], low, high), SUBSTEPS)
            position = batch.backend.qpos[:, dofs:dofs + 3]
            if step == arrive - 1:
                push = np.linalg.norm(position[:, :2] - rest[:, :2], axis=1)
            if step >= arrive + LIFT_STEPS:
                height = np.clip(position[:, 2] - rest[:, 2], 0.0, LIFT_M)
                heights.append(height * np.where(batch.on_table(), ON_TABLE_CREDIT, 1.0))
        lift = np.mean(heights, axis=0)
        return lift / LIFT_M - PUSH_WEIGHT * push, lift, push

    rng = np.random.default_rng(seed)
    std = np.r_[np.full(3, SEARCH["translation_std"]), np.full(NUM_ARM - 3, SEARCH["rotation_std"]),
                np.full(dofs - NUM_ARM, SEARCH["hand_std"])]
    mean = np.zeros(dofs)
    best: tuple[float, np.ndarray, float, float] | None = None
    kinematic = (0.0, np.zeros(dofs), 0.0, 0.0)  # the kinematic grasp's (score, offset, lift, push)
    for iteration in range(SEARCH["iterations"]):
        offsets = mean + std * rng.standard_normal((population, dofs))
        offsets[0] = mean  # the mean itself: at iteration 0 the kinematic grasp
        offsets = np.clip(grasp[None, :dofs] + offsets, *batch.backend.models[0].jnt_range[:dofs].T) - grasp[None, :dofs]
        score, lift, push = close_and_lift(offsets)
        if iteration == 0:
            kinematic = (float(score[0]), offsets[0].copy(), float(lift[0]), float(push[0]))
        top = int(np.argmax(score))
        if best is None or score[top] > best[0]:
            best = (float(score[top]), offsets[top].copy(), float(lift[top]), float(push[top]))
        elites = offsets[np.argsort(-score)[:SEARCH["elites"]]]
        mean, std = elites.mean(axis=0), np.maximum(elites.std(axis=0), SEARCH["min_std"])
    if best[2] == 0.0:  # nothing lifted: the kinematic grasp, not the search's least-pushing miss
        best = kinematic
    tested = np.array(grasp, dtype=float)
    tested[:dofs] += best[1]
    return tested, {"lift_cm": 100 * best[2], "push_cm": 100 * best[3], "kinematic_lift_cm": 100 * kinematic[2],
                    "score": best[0]}

